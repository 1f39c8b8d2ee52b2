"""Combinatorial experiments (MVC, path planning): instances, solver views, node-selection learning."""
