"""Combinatorial experiments of CoPiEr: minimum vertex cover (graph and ILP views) and the views' learners."""
