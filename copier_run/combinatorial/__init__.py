"""Combinatorial experiments (minimum vertex cover, path planning): instances, views and learners."""
