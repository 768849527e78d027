"""Self-supervised collision learning: events, the dynamic dataset, the LSTM, training and the loop (no ROS).

No imports here: the controller node uses the torch-free modules and must not pay for importing torch."""
