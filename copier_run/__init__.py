"""copier-run: co-training for policy learning (CoPiEr, Song et al., UAI 2019)."""

__version__ = "0.1.0"
