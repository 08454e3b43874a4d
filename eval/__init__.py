"""Evaluation: the paper's protocol on held-out levels, any team size."""
