"""Precision, recall and accuracy on a labelled event set, as in the paper's equation (1)."""

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Metrics:
    true_positives: int
    false_positives: int
    true_negatives: int
    false_negatives: int

    @classmethod
    def of(cls, predicted: np.ndarray, actual: np.ndarray) -> "Metrics":
        predicted, actual = np.asarray(predicted, dtype=bool), np.asarray(actual, dtype=bool)
        if predicted.shape != actual.shape:
            raise ValueError(f"predictions of shape {predicted.shape} do not match labels of shape {actual.shape}")
        return cls(int(np.sum(predicted & actual)), int(np.sum(predicted & ~actual)),
                   int(np.sum(~predicted & ~actual)), int(np.sum(~predicted & actual)))

    @property
    def total(self) -> int:
        return self.true_positives + self.false_positives + self.true_negatives + self.false_negatives

    @property
    def misclassified(self) -> int:
        return self.false_positives + self.false_negatives

    @property
    def precision(self) -> float:
        """PPV; 0.0 while nothing is predicted a collision (undefined, and nothing was learnt yet)."""
        predicted = self.true_positives + self.false_positives
        return self.true_positives / predicted if predicted else 0.0

    @property
    def recall(self) -> float:
        """TPR; 0.0 when the set holds no collision (undefined)."""
        actual = self.true_positives + self.false_negatives
        return self.true_positives / actual if actual else 0.0

    @property
    def accuracy(self) -> float:
        return (self.true_positives + self.true_negatives) / self.total if self.total else 1.0

    def summary(self) -> dict:
        return {**asdict(self), "precision": self.precision, "recall": self.recall,
                "accuracy": self.accuracy, "misclassified": self.misclassified}
