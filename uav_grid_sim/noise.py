"""Noisy readings, seeded: what the UAV reads, never what the world is (the collision truth ignores noise).

Each reading of range R, in turn: with probability ``dropout`` no echo (R); else with probability ``spurious`` a
spurious short reading, uniform in 1..the true one; else the true reading plus Gaussian error of ``noise_sigma``
cells, rounded and kept in 1..R. All three off (the default) reads exactly and draws nothing from the stream.
"""

from dataclasses import dataclass

import numpy as np

from uav_grid_sim.settings import Setting, check_settings

NOISE_SIGMA = Setting("noise_sigma", 0.0, "standard deviation of a reading's Gaussian error, in cells (rounded, kept "
                      "in 1..max range); 0: exact", low=0.0, high=100.0)
DROPOUT = Setting("dropout", 0.0, "probability that a reading has no echo and reads its max range", low=0.0, high=1.0)
SPURIOUS = Setting("spurious", 0.0, "probability that a reading is a spurious short one, uniform in 1..the true "
                   "reading", low=0.0, high=1.0)


@dataclass(frozen=True)
class NoiseModel:
    noise_sigma: float = NOISE_SIGMA.field()
    dropout: float = DROPOUT.field()
    spurious: float = SPURIOUS.field()

    def __post_init__(self):
        check_settings(self)

    @property
    def exact(self) -> bool:
        return not (self.noise_sigma or self.dropout or self.spurious)

    def read(self, reading: int, max_range: int, rng: np.random.Generator) -> int:
        if self.dropout and rng.random() < self.dropout:
            return max_range
        if self.spurious and rng.random() < self.spurious:
            return int(rng.integers(1, reading + 1))
        if self.noise_sigma:
            return int(min(max(round(reading + rng.normal(0.0, self.noise_sigma)), 1), max_range))
        return reading
