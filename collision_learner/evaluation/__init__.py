"""Judging what was learnt: the test set's Table I, the collision-free bar, the world's truth, the plots."""
