"""The paper's theory quantities, computed live from each iteration's rollouts.

- ``kl``: mean over a view's visited states of KL(partner || view), averaged over partners; the
  paper reports about 2 on Hopper, 0.23 on Swimmer and 0.008 on Acrobot at the end of training.
- Theorem 2 (discrete, shared actions): from the agreement counts N(a^A = i, a^B = i) of the two
  policies' deterministic actions on A's states mapped to B, an upper bound on A's error against the
  optimal policy, holding with probability 1 - sigma, valid only where every zeta_i > 0 and
  every b_i <= 1 (NaN otherwise).
"""

from __future__ import annotations

import math

import numpy as np
import torch as th

from copier_run.control.learners.aux import dist_params, kl


def mean_kl(me, partners, full: np.ndarray) -> float:
    """Mean KL(partner || me) on the full states ``full``, averaged over partners (Side objects)."""
    with th.inference_mode():
        own = dist_params(me.learner.policy, th.as_tensor(me.inputs(full), dtype=th.float32))
        vals = [kl(dist_params(p.learner.policy, th.as_tensor(p.inputs(full), dtype=th.float32)), own).mean() for p in partners]
    return float(th.stack(vals).mean())


def entropy(side, full: np.ndarray) -> float:
    with th.inference_mode():
        d = side.learner.policy.get_distribution(th.as_tensor(side.inputs(full), dtype=th.float32))
        return float(d.entropy().mean())


def greedy_actions(side, full: np.ndarray) -> np.ndarray:
    with th.inference_mode():
        return dist_params(side.learner.policy, th.as_tensor(side.inputs(full), dtype=th.float32))[0].argmax(-1).numpy()


def agreement_counts(a: np.ndarray, b: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """N(a^B = i) and N(a^A = i, a^B = i) for i = 0..k-1."""
    n_b = np.bincount(b, minlength=k)[:k]
    n_both = np.bincount(b[a == b], minlength=k)[:k]
    return n_b, n_both


def theorem2_bound(n_b: np.ndarray, n_both: np.ndarray, k: int, bits_a: float, bits_b: float, sigma: float) -> float:
    """max_j b_j of Theorem 2, or NaN where it is vacuous.

    The theorem (via Dasgupta et al.'s Corollary 5) holds only when every zeta_i > 0 and every
    b_i <= 1; outside that it says nothing, and NaN says so rather than a number above 1.
    """
    b_vals = []
    for i in range(k):
        if n_b[i] == 0:
            return float("nan")  # epsilon_i is infinite: zeta_i = -inf
        p_same = n_both[i] / n_b[i]
        p_diff = 1.0 - p_same
        eps = math.sqrt((math.log(2) * (bits_a + bits_b) + math.log(2 * k / sigma)) / (2 * n_b[i]))
        zeta = p_same - p_diff - 2 * eps
        if zeta <= 0:
            return float("nan")
        b_vals.append((p_diff + eps) / zeta)
    bound = max(b_vals)
    return float(bound) if bound <= 1 else float("nan")
