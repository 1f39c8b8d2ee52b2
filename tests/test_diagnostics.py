"""Theorem 2 of the paper (section 4.2) on hand-made action arrays, and the live KL diagnostics."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from omegaconf import OmegaConf

from copier_run.config import LearnerConfig
from copier_run.diagnostics import agreement_counts, entropy, greedy_actions, mean_kl, theorem2_bound
from copier_run.exchange import Side
from copier_run.learners import build
from copier_run.learners.aux import dist_params, kl
from copier_run.views import View, ViewInput

th.set_num_threads(1)


def paired(blocks):
    """Action arrays from blocks (a^A, a^B, count)."""
    a = np.concatenate([np.full(c, i) for i, _, c in blocks])
    b = np.concatenate([np.full(c, j) for _, j, c in blocks])
    return a.astype(np.int64), b.astype(np.int64)


def bound_by_hand(a, b, k, bits_a, bits_b, sigma):
    """max_j b_j of Theorem 2, written out from the paper's definitions."""
    bs = []
    for i in range(k):
        n_bi = int(np.sum(b == i))
        if n_bi == 0:
            return float("nan")
        p_same = np.sum((a == i) & (b == i)) / n_bi  # P(a^A = i | a^B = i)
        p_diff = np.sum((a != i) & (b == i)) / n_bi  # P(a^A != i | a^B = i)
        eps = math.sqrt((math.log(2) * (bits_a + bits_b) + math.log(2 * k / sigma)) / (2 * n_bi))
        zeta = p_same - p_diff - 2 * eps
        if zeta <= 0:
            return float("nan")
        bs.append((p_diff + eps) / zeta)
    return max(bs)


def test_agreement_counts_by_hand():
    a = np.array([0, 1, 1, 2, 0, 2, 2, 1])
    b = np.array([0, 1, 0, 2, 0, 1, 2, 2])
    n_b, n_both = agreement_counts(a, b, 3)
    np.testing.assert_array_equal(n_b, [3, 2, 3])  # N(a^B = i)
    np.testing.assert_array_equal(n_both, [2, 1, 2])  # N(a^A = i, a^B = i)
    # the partner's actions are the conditioning ones: swapping the arguments changes N(a^B = i)
    n_b2, n_both2 = agreement_counts(b, a, 3)
    np.testing.assert_array_equal(n_b2, [2, 3, 3])
    np.testing.assert_array_equal(n_both2, n_both)


def test_agreement_counts_pads_to_k():
    n_b, n_both = agreement_counts(np.array([0, 0]), np.array([0, 1]), 4)
    np.testing.assert_array_equal(n_b, [1, 1, 0, 0])
    np.testing.assert_array_equal(n_both, [1, 0, 0, 0])


@pytest.mark.parametrize(
    "blocks, k, bits, sigma",
    [
        # k = 2: strong agreement on many states
        ([(0, 0, 950), (1, 0, 50), (1, 1, 760), (0, 1, 40)], 2, (4.0, 6.0), 0.05),
        # k = 2 with a tighter confidence
        ([(0, 0, 5000), (1, 0, 100), (1, 1, 3000), (0, 1, 90)], 2, (10.0, 10.0), 0.01),
        # k = 3, disagreements spread over the other actions
        ([(0, 0, 900), (1, 0, 30), (2, 0, 20), (1, 1, 700), (0, 1, 10), (2, 1, 25),
          (2, 2, 1200), (0, 2, 40), (1, 2, 5)], 3, (8.0, 2.0), 0.1),
    ],
)
def test_theorem2_bound_matches_the_paper(blocks, k, bits, sigma):
    a, b = paired(blocks)
    rng = np.random.default_rng(0)
    perm = rng.permutation(len(a))  # order does not matter
    a, b = a[perm], b[perm]
    n_b, n_both = agreement_counts(a, b, k)
    got = theorem2_bound(n_b, n_both, k, bits[0], bits[1], sigma)
    want = bound_by_hand(a, b, k, bits[0], bits[1], sigma)
    assert math.isfinite(want) and 0 < want < 1
    assert got == pytest.approx(want, rel=1e-12)


def test_theorem2_bound_first_case_numbers():
    # the first case above, computed with numbers: N(a^B=0) = 1000, N(a^B=1) = 800
    a, b = paired([(0, 0, 950), (1, 0, 50), (1, 1, 760), (0, 1, 40)])
    n_b, n_both = agreement_counts(a, b, 2)
    c = math.log(2) * 10 + math.log(4 / 0.05)
    e0, e1 = math.sqrt(c / 2000), math.sqrt(c / 1600)
    b0 = (0.05 + e0) / (0.95 - 0.05 - 2 * e0)
    b1 = (0.05 + e1) / (0.95 - 0.05 - 2 * e1)
    assert theorem2_bound(n_b, n_both, 2, 4.0, 6.0, 0.05) == pytest.approx(max(b0, b1), rel=1e-12)
    assert max(b0, b1) == pytest.approx(b1)  # the rarer action has the larger epsilon


def test_theorem2_bound_grows_with_policy_bits_and_confidence():
    a, b = paired([(0, 0, 950), (1, 0, 50), (1, 1, 760), (0, 1, 40)])
    n_b, n_both = agreement_counts(a, b, 2)
    base = theorem2_bound(n_b, n_both, 2, 4.0, 6.0, 0.05)
    assert theorem2_bound(n_b, n_both, 2, 20.0, 6.0, 0.05) > base
    assert theorem2_bound(n_b, n_both, 2, 4.0, 6.0, 0.001) > base


def test_theorem2_bound_nan_when_some_zeta_is_not_positive():
    # action 1: a^A agrees only 60% of the time -> zeta_1 = 0.6 - 0.4 - 2 eps < 0
    a, b = paired([(0, 0, 990), (1, 0, 10), (1, 1, 60), (0, 1, 40)])
    n_b, n_both = agreement_counts(a, b, 2)
    assert math.isnan(bound_by_hand(a, b, 2, 1.0, 1.0, 0.05))
    assert math.isnan(theorem2_bound(n_b, n_both, 2, 1.0, 1.0, 0.05))


def test_theorem2_bound_nan_when_zeta_is_killed_by_epsilon():
    # perfect agreement, but so few samples (or so many bits) that 2 eps >= 1
    a, b = paired([(0, 0, 5), (1, 1, 5)])
    n_b, n_both = agreement_counts(a, b, 2)
    assert math.isnan(theorem2_bound(n_b, n_both, 2, 1.0, 1.0, 0.05))
    a, b = paired([(0, 0, 5000), (1, 1, 5000)])
    n_b, n_both = agreement_counts(a, b, 2)
    assert math.isfinite(theorem2_bound(n_b, n_both, 2, 1.0, 1.0, 0.05))
    assert math.isnan(theorem2_bound(n_b, n_both, 2, 32 * 5000.0, 32 * 5000.0, 0.05))


def test_theorem2_bound_nan_when_the_partner_never_chooses_an_action():
    # a^B never equals 2 (k = 3), even though a^A does
    a, b = paired([(0, 0, 3000), (1, 1, 3000), (2, 0, 10), (2, 1, 10)])
    n_b, n_both = agreement_counts(a, b, 3)
    assert n_b[2] == 0
    assert math.isnan(theorem2_bound(n_b, n_both, 3, 1.0, 1.0, 0.05))
    # with only the two actions the partner uses, the bound exists
    assert math.isfinite(theorem2_bound(n_b[:2], n_both[:2], 2, 1.0, 1.0, 0.05))


# --------------------------------------------------------------------------- live diagnostics
def side(name, indices, seed, space):
    v = View(name, tuple(indices), 4)
    cfg = OmegaConf.structured(LearnerConfig)
    cfg.n_envs, cfg.n_steps, cfg.net_arch = 1, 4, [8]
    lrn = build(cfg, gym.spaces.Box(-np.inf, np.inf, (v.dim,), np.float32), space, seed)
    with th.no_grad():
        lrn.policy.action_net.weight.normal_(0, 1, generator=th.Generator().manual_seed(seed))
    return Side(name, lrn, ViewInput(v), None)


@pytest.mark.parametrize("space", [gym.spaces.Discrete(3), gym.spaces.Box(-1, 1, (2,), np.float32)])
def test_mean_kl_and_entropy(space):
    me, p1, p2 = side("A", [1, 2, 3], 0, space), side("B", [0, 2, 3], 1, space), side("C", [0, 1], 2, space)
    full = np.random.default_rng(0).normal(size=(20, 4))

    def params(s):
        with th.no_grad():
            return dist_params(s.learner.policy, th.as_tensor(s.inputs(full), dtype=th.float32))

    k1, k2 = float(kl(params(p1), params(me)).mean()), float(kl(params(p2), params(me)).mean())
    assert k1 > 0 and k2 > 0 and k1 != pytest.approx(k2)
    assert mean_kl(me, [p1], full) == pytest.approx(k1, rel=1e-5)
    assert mean_kl(me, [p1, p2], full) == pytest.approx((k1 + k2) / 2, rel=1e-5)
    with th.no_grad():
        d = me.learner.policy.get_distribution(th.as_tensor(me.inputs(full), dtype=th.float32))
        assert entropy(me, full) == pytest.approx(float(d.entropy().mean()), rel=1e-5)


def test_greedy_actions_are_argmax_of_own_view():
    me = side("A", [1, 3], 0, gym.spaces.Discrete(3))
    full = np.random.default_rng(1).normal(size=(30, 4))
    with th.no_grad():
        logits = me.learner.policy.get_distribution(th.as_tensor(full[:, [1, 3]], dtype=th.float32)).distribution.logits
    np.testing.assert_array_equal(greedy_actions(me, full), logits.argmax(-1).numpy())
    assert len(set(greedy_actions(me, full))) > 1
