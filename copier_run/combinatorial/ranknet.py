"""RankNet (Burges et al. 2005) scorer for learned node selection.

An MLP s(x) maps a node's feature vector to a score; it is trained on pairs
(x_good, x_other) with the loss BCE(sigmoid(s(x_good) - s(x_other)), 1), i.e.
softplus(s(x_other) - s(x_good)).  The mirrored pair (x_other, x_good) with
label 0 gives exactly the same loss term, so it is not added.

Depth and width are parameters: the authors' code used 3 hidden layers of 64
(our default); the He/Daume/Eisner paper describes 2.
"""

from __future__ import annotations

import copy
import hashlib
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn


@dataclass
class RankNetConfig:
    """Architecture and training settings (all saved with the model)."""

    hidden: tuple[int, ...] = (64, 64, 64)  # widths of the ReLU hidden layers
    lr: float = 1e-3  # Adam learning rate
    weight_decay: float = 0.0  # Adam L2 penalty
    batch_size: int = 256  # pairs per gradient step
    max_epochs: int = 200  # upper bound on passes over the training pairs
    patience: int = 10  # stop after this many epochs without a better validation loss
    val_fraction: float = 0.2  # held-out share of the pairs when no validation pairs are given
    seed: int = 0  # torch.manual_seed for the weights, numpy/torch generators for splits/shuffles


def _mlp(n_features: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = n_features
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, 1))
    return nn.Sequential(*layers)


def pair_loss(s_good: torch.Tensor, s_other: torch.Tensor) -> torch.Tensor:
    """Mean BCE of sigmoid(s_good - s_other) against label 1 (numerically stable form)."""
    return nn.functional.softplus(s_other - s_good).mean()


@dataclass
class FitHistory:
    """Per-epoch losses of one fit; best_epoch indexes val_loss (-1 if no validation)."""

    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    best_epoch: int = -1
    stopped_early: bool = False


class RankNet:
    """Scores feature rows; higher score = node to expand first.

    Inputs are standardised with the mean/std of the training rows (both sides
    of every pair), stored with the model.  `score` runs in numpy (a tiny MLP
    on a handful of rows per call: numpy avoids torch's per-call overhead).
    """

    def __init__(self, n_features: int, config: RankNetConfig | None = None):
        self.n_features = int(n_features)
        self.config = config or RankNetConfig()
        torch.manual_seed(self.config.seed)
        self.net = _mlp(self.n_features, tuple(self.config.hidden))
        self.mean = np.zeros(self.n_features, dtype=np.float32)
        self.std = np.ones(self.n_features, dtype=np.float32)
        self.history = FitHistory()
        self._sync_numpy()

    # ---- inference -------------------------------------------------------
    def _sync_numpy(self) -> None:
        # Cache the weights as numpy arrays for `score`.
        self._layers = [
            (m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy())
            for m in self.net
            if isinstance(m, nn.Linear)
        ]

    def score(self, X: np.ndarray) -> np.ndarray:
        """Scores of the rows of X (shape (n, n_features)) -> float32 array of shape (n,)."""
        h = (np.asarray(X, dtype=np.float32) - self.mean) / self.std
        for i, (w, b) in enumerate(self._layers):
            h = h @ w + b
            if i < len(self._layers) - 1:
                np.maximum(h, 0.0, out=h)
        return h[:, 0]

    def digest(self) -> str:
        """A hash of everything `score` uses (standardisation and weights): two rankers with the same
        digest score every row alike, so a DAgger solve guided by one stands for the other's."""
        h = hashlib.sha256()
        for a in [self.mean, self.std] + [x for layer in self._layers for x in layer]:
            h.update(np.ascontiguousarray(a, dtype=np.float32).tobytes())
        return h.hexdigest()

    def pair_accuracy(self, good: np.ndarray, other: np.ndarray) -> float:
        """Share of pairs whose good row scores strictly higher."""
        return float(np.mean(self.score(good) > self.score(other)))

    # ---- training --------------------------------------------------------
    def _torch_loss(self, g: torch.Tensor, o: torch.Tensor) -> torch.Tensor:
        return pair_loss(self.net(g)[:, 0], self.net(o)[:, 0])

    def fit(
        self,
        good: np.ndarray,
        other: np.ndarray,
        val_good: np.ndarray | None = None,
        val_other: np.ndarray | None = None,
    ) -> FitHistory:
        """Train from fresh weights on pairs (good[i] should outrank other[i]).

        Validation pairs: the given ones, else a seeded `val_fraction` split of
        the training pairs (none if fewer than 10 pairs: then all max_epochs
        run).  Early stopping: stop when the validation loss has not improved
        for `patience` epochs and restore the best epoch's weights.
        """
        # A 64-wide MLP on a few thousand pairs: intra-op threads only add synchronisation
        # (measured 0.7 s with 1 thread vs 74 s with 2 on a loaded 2-core machine).
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return self._fit(good, other, val_good, val_other)
        finally:
            torch.set_num_threads(threads)

    def _fit(self, good, other, val_good, val_other) -> FitHistory:
        cfg = self.config
        good = np.asarray(good, dtype=np.float32)
        other = np.asarray(other, dtype=np.float32)
        if good.shape != other.shape or good.ndim != 2 or good.shape[1] != self.n_features:
            raise ValueError(f"pairs must be two (n, {self.n_features}) arrays, got {good.shape} and {other.shape}")
        if len(good) == 0:
            raise ValueError("no training pairs")
        if val_good is None and len(good) >= 10 and cfg.val_fraction > 0:
            perm = np.random.default_rng(cfg.seed).permutation(len(good))
            n_val = max(1, int(round(cfg.val_fraction * len(good))))
            val_idx, tr_idx = perm[:n_val], perm[n_val:]
            val_good, val_other = good[val_idx], other[val_idx]
            good, other = good[tr_idx], other[tr_idx]

        rows = np.concatenate([good, other])
        self.mean = rows.mean(axis=0).astype(np.float32)
        std = rows.std(axis=0)
        self.std = np.where(std > 1e-8, std, 1.0).astype(np.float32)  # constant features pass through centred

        torch.manual_seed(cfg.seed)
        self.net = _mlp(self.n_features, tuple(cfg.hidden))
        opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        gen = torch.Generator().manual_seed(cfg.seed)

        def std_t(a):
            return torch.from_numpy((np.asarray(a, dtype=np.float32) - self.mean) / self.std)

        g_t, o_t = std_t(good), std_t(other)
        has_val = val_good is not None and len(val_good) > 0
        if has_val:
            vg_t, vo_t = std_t(val_good), std_t(val_other)

        hist = FitHistory()
        best_val, best_state, bad = float("inf"), None, 0
        n = len(g_t)
        for epoch in range(cfg.max_epochs):
            self.net.train()
            perm = torch.randperm(n, generator=gen)
            total = 0.0
            for start in range(0, n, cfg.batch_size):
                idx = perm[start : start + cfg.batch_size]
                loss = self._torch_loss(g_t[idx], o_t[idx])
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += loss.item() * len(idx)
            hist.train_loss.append(total / n)
            if not has_val:
                continue
            self.net.eval()
            with torch.no_grad():
                vl = float(self._torch_loss(vg_t, vo_t))
            hist.val_loss.append(vl)
            if vl < best_val - 1e-7:
                best_val, best_state, bad = vl, copy.deepcopy(self.net.state_dict()), 0
                hist.best_epoch = epoch
            else:
                bad += 1
                if bad >= cfg.patience:
                    hist.stopped_early = True
                    break
        if best_state is not None:
            self.net.load_state_dict(best_state)
        self.net.eval()
        self.history = hist
        self._sync_numpy()
        return hist

    # ---- persistence -----------------------------------------------------
    def save(self, path) -> None:
        """torch.save of {state_dict, mean, std, n_features, config, history} (``path``: a file name
        or a binary file object)."""
        cfg = asdict(self.config)
        cfg["hidden"] = list(cfg["hidden"])
        torch.save(
            {
                "state_dict": self.net.state_dict(),
                "mean": torch.from_numpy(self.mean.copy()),
                "std": torch.from_numpy(self.std.copy()),
                "n_features": self.n_features,
                "config": cfg,
                "history": asdict(self.history),
            },
            path,
        )

    @classmethod
    def load(cls, path) -> "RankNet":
        """Inverse of `save`."""
        blob = torch.load(path, weights_only=True)
        cfg = dict(blob["config"])
        cfg["hidden"] = tuple(cfg["hidden"])
        net = cls(blob["n_features"], RankNetConfig(**cfg))
        net.net.load_state_dict(blob["state_dict"])
        net.net.eval()
        net.mean = blob["mean"].numpy().astype(np.float32)
        net.std = blob["std"].numpy().astype(np.float32)
        net.history = FitHistory(**blob.get("history", {}))  # absent in files saved before it was kept
        net._sync_numpy()
        return net
