"""Learners: an SB3 on-policy algorithm plus an auxiliary target (``sb3.py``, ``aux.py``, ``pg.py``).

This module holds only the checks of a learner's settings, so that checking a command line (and
refusing a bad one) does not import torch and SB3 (3 s of CPU); ``build``, ``Learner`` and
``param_count`` are loaded from ``sb3.py`` on first use.
"""

from __future__ import annotations

import math

from copier_run.errors import ConfigError

ALGO_NAMES = ("pg", "ppo", "a2c")
ACTIVATION_NAMES = ("tanh", "relu")
_LAZY = ("build", "Learner", "param_count", "SpacesEnv", "ALGOS", "ACTIVATIONS")


#: learner key -> (low, high, low excluded): the range each number must lie in (all finite)
RANGES = {
    "n_steps": (1, 10**6, False),
    "n_envs": (1, 4096, False),
    "batch_size": (1, 10**7, False),
    "n_epochs": (1, 10_000, False),
    "learning_rate": (0.0, 10.0, True),
    "gamma": (0.0, 1.0, True),
    "gae_lambda": (0.0, 1.0, False),
    "ent_coef": (0.0, 100.0, False),
    "vf_coef": (0.0, 100.0, False),
    "max_grad_norm": (0.0, 1e6, True),
    "clip_range": (0.0, 10.0, True),
    "log_std_init": (-20.0, 5.0, False),  # std from 2e-9 to 148: beyond is a typo
    "baseline_reg": (0.0, 1e6, False),
}


def check_value(full_key: str, name: str, value) -> None:
    """One learner setting: a known algo/activation, a layer list, or a finite number in range."""
    if name == "algo" and value not in ALGO_NAMES:
        raise ConfigError(full_key, value, f"unknown learner; choose one of {', '.join(ALGO_NAMES)}")
    if name == "activation" and value not in ACTIVATION_NAMES:
        raise ConfigError(full_key, value, f"choose one of {', '.join(ACTIVATION_NAMES)}")
    if name == "net_arch" and (len(value) > 16 or any(not 1 <= w <= 65536 for w in value)):
        raise ConfigError(full_key, list(value), "needs at most 16 layers of 1 to 65536 units")
    if name in RANGES:
        lo, hi, open_lo = RANGES[name]
        if not math.isfinite(value) or not (lo < value if open_lo else lo <= value) or value > hi:
            raise ConfigError(full_key, value, f"must lie in {'(' if open_lo else '['}{lo}, {hi}]")


def check(cfg, key: str) -> None:
    """Reject a bad learner setting with a line naming the config key (``learner.gamma``)."""
    for name, value in cfg.items():
        check_value(f"{key}.{name}", name, value)


def __getattr__(name: str):
    if name in _LAZY:
        from copier_run.control.learners import sb3

        return getattr(sb3, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
