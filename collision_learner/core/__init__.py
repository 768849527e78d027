"""The learning itself: events, memory, the LSTM and its kernel, training, the veto, the learner, the loop."""
