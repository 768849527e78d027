"""The trained classifier as users load it: ``load_classifier(path).predict_proba(events)``."""

import pickle
from pathlib import Path

import numpy as np
import torch

from collision_learner.core.model import CollisionLSTM, ModelConfig, scale_events, sigmoid

FORMAT_VERSION = 1


class CollisionClassifier:
    """Answers "does a forward move from this event collide?" for raw integer events (N, n+1)."""

    def __init__(self, config: ModelConfig, seed: int = 0):
        torch.manual_seed(seed)
        self.config = config
        self.network = CollisionLSTM(config).eval()
        self.class_weight = 1.0     # of the network's last training phase

    def predict_proba(self, events) -> np.ndarray:
        """The network's probability of each event, which the veto holds against the risk; events are integer rows
        (x1, ..., xn, speed). Trained with a class weight it leans towards a collision (``collision_probability``)."""
        return sigmoid(self.network.logits(scale_events(events, self.config)))

    def collision_probability(self, events) -> np.ndarray:
        """Each event's collision probability, as the network estimates it with its class weight undone."""
        return self.unweighted(self.predict_proba(events))

    def unweighted(self, probabilities) -> np.ndarray:
        """The probability ``p`` under class weight ``w`` is ``w y / (w y + 1 - y)`` of the frequency ``y`` it was
        trained on (the loss's least point), so ``y = p / (w - (w - 1) p)``."""
        probabilities = np.asarray(probabilities, dtype=np.float64)
        return probabilities / (self.class_weight - (self.class_weight - 1) * probabilities)

    def predict(self, events) -> np.ndarray:
        """True where a forward move is predicted to collide."""
        return self.predict_proba(events) >= self.config.risk

    def predict_all_events(self) -> np.ndarray:
        """``predict(events.all_events(n, max_range))``, in that order, computing each shared prefix once."""
        return sigmoid(self.network.logits_of_all_events()) >= self.config.risk

    def save(self, path) -> None:
        torch.save({"format_version": FORMAT_VERSION, "config": self.config.to_dict(),
                    "state_dict": self.network.state_dict(), "class_weight": self.class_weight}, Path(path))


def load_classifier(path) -> CollisionClassifier:
    """Load a classifier written by ``CollisionClassifier.save`` (``model.pt`` in an experiment's output)."""
    path = Path(path)
    try:
        saved = torch.load(path, map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as error:
        raise ValueError(f"cannot load classifier from {str(path)!r}: {error}") from None
    if not isinstance(saved, dict) or saved.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{str(path)!r} is not a collision classifier of format version {FORMAT_VERSION}")
    try:
        config = dict(saved["config"])
        if "threshold" in config:          # a model.pt written before the threshold became the risk level
            config["risk"] = config.pop("threshold")
        classifier = CollisionClassifier(ModelConfig(**config))
        classifier.network.load_state_dict(saved["state_dict"])
        classifier.class_weight = float(saved.get("class_weight", 1.0))     # older files: taken as unweighted
    except (KeyError, TypeError, ValueError, RuntimeError) as error:   # config and weights that do not agree
        raise ValueError(f"{str(path)!r} is not a whole collision classifier: {str(error).splitlines()[0]}") from None
    return classifier
