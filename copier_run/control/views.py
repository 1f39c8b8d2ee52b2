"""Views: each view observes a subset of the coordinates of the full state.

A view is nothing but the indices it keeps. Because every view of a control task is a projection
of the same full state, the trajectory mapping f_{A->B} of the paper (Assumption 1) is: take the full
states that A visited and project them with B's indices. The runner therefore keeps full states and
lets each policy see its own projection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from copier_run.errors import ConfigError

NAMES = "ABCDEFGHIJKLMNOPQRSTUVWXYZ"
SPLITS = ("first_second", "odd_even", "full", "thirds")


@dataclass(frozen=True)
class View:
    name: str
    indices: tuple[int, ...]
    full_dim: int

    @property
    def dim(self) -> int:
        return len(self.indices)

    def project(self, full: np.ndarray) -> np.ndarray:
        """The view's observation of full states (last axis = state coordinates)."""
        return full[..., list(self.indices)]

    def mask(self) -> np.ndarray:
        """1 on the kept coordinates, 0 on the dropped ones (for the union baseline)."""
        m = np.zeros(self.full_dim, dtype=np.float32)
        m[list(self.indices)] = 1.0
        return m


def split_indices(split: str, n: int) -> list[list[int]]:
    """The kept indices of each view for a named split of an n-dimensional state."""
    every = list(range(n))
    if split == "first_second":  # A drops coordinate 0, B drops coordinate 1 (paper's Acrobot)
        return [[i for i in every if i != 0], [i for i in every if i != 1]]
    if split == "odd_even":  # A drops the even indices, B the odd ones (Swimmer, Hopper)
        return [[i for i in every if i % 2 == 1], [i for i in every if i % 2 == 0]]
    if split == "full":  # no split: two views of the whole state
        return [every, list(every)]
    if split == "thirds":  # view j drops the indices congruent to j mod 3
        return [[i for i in every if i % 3 != j] for j in range(3)]
    raise ConfigError("views.split", split, f"unknown split; choose one of {', '.join(SPLITS)}")


def make_views(split: str, custom: dict[str, list[int] | None], n: int) -> tuple[str, list[View]]:
    """Build the views and the name used in the results path.

    ``custom`` maps ``a``, ``b``, ... to explicit kept-index lists; if any is given they replace the
    named split (and must be given for at least two views, from ``a`` on, without gaps).
    """
    given = {k: v for k, v in custom.items() if v is not None}
    if given:
        keys = sorted(given)
        expected = [c.lower() for c in NAMES[: len(keys)]]
        lists = [list(given[k]) for k in keys]
        for key, idx in zip(keys, lists):  # a bad list is named before a missing one
            check_indices(f"views.{key}", idx, n)
        if keys != expected:
            raise ConfigError(f"views.{keys[-1]}", given[keys[-1]], "custom views must be a, b, ... without gaps")
        if len(keys) < 2:
            raise ConfigError("views.b", None, "custom views need at least views.a and views.b")
        name = "custom-" + "-".join(k + "_".join(map(str, v)) for k, v in zip(keys, lists))
    else:
        lists = split_indices(split, n)
        for j, idx in enumerate(lists):
            check_indices(f"views.split={split} view {NAMES[j]}", idx, n)
        name = split
    return name, [View(NAMES[j], tuple(idx), n) for j, idx in enumerate(lists)]


def check_indices(key: str, idx: list[int], n: int) -> None:
    if len(idx) == 0:
        raise ConfigError(key, idx, "a view needs at least one coordinate")
    for i in idx:
        if not isinstance(i, int) or isinstance(i, bool):
            raise ConfigError(key, idx, f"index {i!r} is not an integer")
        if i < 0:
            raise ConfigError(key, idx, f"index {i} is negative")
        if i >= n:
            raise ConfigError(key, idx, f"index {i} is out of range for an observation of size {n}")
    if len(set(idx)) != len(idx):
        dup = sorted({i for i in idx if idx.count(i) > 1})
        raise ConfigError(key, idx, f"duplicated indices {dup}")


class ViewInput:
    """A policy's input for one view: the view's coordinates of each full state."""

    def __init__(self, view: View):
        self.view = view
        self.dim = view.dim

    def __call__(self, full: np.ndarray) -> np.ndarray:
        """Full states (..., E, D), one per env slot, to policy inputs (..., E, d)."""
        return self.view.project(full)

    def rows(self, full: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """Full states (N, D) that came from env slots ``slots`` to policy inputs (N, d)."""
        return self.view.project(full)


class UnionInput:
    """The union baseline's input: env slot i shows view i mod k, dropped coordinates zeroed."""

    def __init__(self, views: list[View], n_envs: int):
        self.dim = views[0].full_dim
        self.masks = np.stack([views[i % len(views)].mask() for i in range(n_envs)])

    def __call__(self, full: np.ndarray) -> np.ndarray:
        return full * self.masks

    def rows(self, full: np.ndarray, slots: np.ndarray) -> np.ndarray:
        return full * self.masks[slots]


class MaskInput:
    """A full-size input with one view's dropped coordinates zeroed (evaluating the union policy)."""

    def __init__(self, view: View):
        self.dim = view.full_dim
        self.m = view.mask()

    def __call__(self, full: np.ndarray) -> np.ndarray:
        return full * self.m

    def rows(self, full: np.ndarray, slots: np.ndarray) -> np.ndarray:
        return full * self.m
