"""Self-supervised collision learning: events, the dynamic dataset, the LSTM, training, the learner core and
the in-process loop, in plain Python. ``collision_learner.ros`` holds the ROS nodes around it.

No imports here: the controller node uses the torch-free modules and must not pay for importing torch."""
