"""Self-supervised collision learning: events, the dynamic dataset, the LSTM, training and the loop (no ROS)."""

from collision_learner.classifier import CollisionClassifier, load_classifier

__all__ = ["CollisionClassifier", "load_classifier"]
