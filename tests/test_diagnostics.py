"""Theorem 2 of the paper (section 4.2) on hand-made action arrays, and the live KL diagnostics."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from omegaconf import OmegaConf

from copier_run.config import LearnerConfig
from copier_run.control.diagnostics import agreement_counts, entropy, greedy_actions, mean_kl, theorem2_bound
from copier_run.control.exchange import Side
from copier_run.control.learners import build
from copier_run.control.learners.aux import dist_params
from copier_run.control.views import View, ViewInput

th.set_num_threads(1)


def paired(blocks):
    """Action arrays from blocks (a^A, a^B, count)."""
    a = np.concatenate([np.full(c, i) for i, _, c in blocks])
    b = np.concatenate([np.full(c, j) for _, j, c in blocks])
    return a.astype(np.int64), b.astype(np.int64)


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


def test_theorem2_bound_by_hand():
    """k = 2, |pi^A| = |pi^B| = 10 bits, sigma = 0.05; every number below worked out by hand."""
    n_b = np.array([400, 600])  # N(a^B = 0), N(a^B = 1)
    n_both = np.array([380, 570])  # N(a^A = 0, a^B = 0), N(a^A = 1, a^B = 1)
    # P-hat(same | a^B = 0) = 380 / 400 = 0.95, P-hat(diff | a^B = 0) = 20 / 400 = 0.05
    # P-hat(same | a^B = 1) = 570 / 600 = 0.95, P-hat(diff | a^B = 1) = 30 / 600 = 0.05
    # numerator of eps: ln2 * (10 + 10) + ln(2 * 2 / 0.05) = 13.862944 + ln 80 (4.382027) = 18.244971
    # eps_0 = sqrt(18.244971 / (2 * 400)) = sqrt(0.0228062) = 0.1510173
    # eps_1 = sqrt(18.244971 / (2 * 600)) = sqrt(0.0152041) = 0.1233051
    # zeta_0 = 0.95 - 0.05 - 2 * 0.1510173 = 0.5979655
    # zeta_1 = 0.95 - 0.05 - 2 * 0.1233051 = 0.6533898
    # b_0 = (0.05 + 0.1510173) / 0.5979655 = 0.2010173 / 0.5979655 = 0.3361687
    # b_1 = (0.05 + 0.1233051) / 0.6533898 = 0.1733051 / 0.6533898 = 0.2652399
    # max_j b_j = b_0 (the rarer action has the larger eps) = 0.3361687
    got = theorem2_bound(n_b, n_both, 2, 10.0, 10.0, 0.05)
    assert got == pytest.approx(0.3361687, abs=1e-6)
    # the same counts from action arrays, in any order
    a, b = paired([(0, 0, 380), (1, 0, 20), (1, 1, 570), (0, 1, 30)])
    perm = np.random.default_rng(0).permutation(len(a))
    nb2, nboth2 = agreement_counts(a[perm], b[perm], 2)
    np.testing.assert_array_equal(nb2, n_b)
    np.testing.assert_array_equal(nboth2, n_both)


def test_theorem2_bound_by_hand_second_case():
    """N(a^B=0) = 1000 (950 agree), N(a^B=1) = 800 (760 agree), |pi| = 4 + 6 bits, sigma = 0.05."""
    # ln2 * 10 + ln 80 = 6.931472 + 4.382027 = 11.313498
    # eps_0 = sqrt(11.313498 / 2000) = 0.0752114, zeta_0 = 0.9 - 0.1504227 = 0.7495773,
    #   b_0 = 0.1252114 / 0.7495773 = 0.1670426
    # eps_1 = sqrt(11.313498 / 1600) = 0.0840889, zeta_1 = 0.9 - 0.1681777 = 0.7318223,
    #   b_1 = 0.1340889 / 0.7318223 = 0.1832260  -> max = b_1
    got = theorem2_bound(np.array([1000, 800]), np.array([950, 760]), 2, 4.0, 6.0, 0.05)
    assert got == pytest.approx(0.1832260, abs=1e-6)


def test_theorem2_bound_nan_when_some_b_is_above_one():
    """zeta_i > 0 for both actions, but b_0 > 1: the theorem needs b_i <= 1 (Corollary, appendix)."""
    # action 0: P-hat(same) = 320 / 400 = 0.8, P-hat(diff) = 0.2; eps_0 = 0.1510173 (as above)
    #   zeta_0 = 0.8 - 0.2 - 0.3020345 = 0.2979655 > 0, b_0 = 0.3510173 / 0.2979655 = 1.1780467 > 1
    # action 1: as in test_theorem2_bound_by_hand, b_1 = 0.2652399
    n_b, n_both = np.array([400, 600]), np.array([320, 570])
    assert math.isnan(theorem2_bound(n_b, n_both, 2, 10.0, 10.0, 0.05))
    # with the other action's counts in place of action 0 the bound exists: it is b_1's counts twice
    # (eps at N = 600 both times), 0.2652399
    assert theorem2_bound(np.array([600, 600]), np.array([570, 570]), 2, 10.0, 10.0, 0.05) == pytest.approx(
        0.2652399, abs=1e-6)


def test_theorem2_bound_grows_with_policy_bits_and_confidence():
    a, b = paired([(0, 0, 950), (1, 0, 50), (1, 1, 760), (0, 1, 40)])
    n_b, n_both = agreement_counts(a, b, 2)
    base = theorem2_bound(n_b, n_both, 2, 4.0, 6.0, 0.05)
    assert theorem2_bound(n_b, n_both, 2, 20.0, 6.0, 0.05) > base
    assert theorem2_bound(n_b, n_both, 2, 4.0, 6.0, 0.001) > base


def test_theorem2_bound_nan_when_some_zeta_is_not_positive():
    # action 1: a^A agrees on 60 of the 100 states where a^B = 1: P-hat(same) = 0.6, P-hat(diff) = 0.4;
    # eps_1 = sqrt((ln2 * (1 + 1) + ln 80) / 200) = sqrt(5.768321 / 200) = 0.1698282,
    # zeta_1 = 0.6 - 0.4 - 0.3396563 = -0.1396563 <= 0 (action 0 alone would give a bound)
    a, b = paired([(0, 0, 990), (1, 0, 10), (1, 1, 60), (0, 1, 40)])
    n_b, n_both = agreement_counts(a, b, 2)
    np.testing.assert_array_equal(n_b, [1000, 100])
    np.testing.assert_array_equal(n_both, [990, 60])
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


def kl_by_formula(p, q):
    """Per-state KL(p || q) in numpy from the closed forms: categorical sum_a p_a (ln p_a - ln q_a),
    diagonal Gaussian sum_d [ln(s_q / s_p) + (s_p^2 + (m_p - m_q)^2) / (2 s_q^2) - 1/2]."""
    if len(p) == 1:
        lp = p[0] - np.log(np.exp(p[0]).sum(-1, keepdims=True))
        lq = q[0] - np.log(np.exp(q[0]).sum(-1, keepdims=True))
        return (np.exp(lp) * (lp - lq)).sum(-1)
    (mp, sp), (mq, sq) = p, q
    return (np.log(sq / sp) + (sp**2 + (mp - mq) ** 2) / (2 * sq**2) - 0.5).sum(-1)


def entropy_by_formula(p):
    """Per-state entropy: categorical -sum_a p_a ln p_a; diagonal Gaussian sum_d ln(s_d sqrt(2 pi e))."""
    if len(p) == 1:
        lp = p[0] - np.log(np.exp(p[0]).sum(-1, keepdims=True))
        return -(np.exp(lp) * lp).sum(-1)
    return np.log(p[1] * math.sqrt(2 * math.pi * math.e)).sum(-1)


@pytest.mark.parametrize("space", [gym.spaces.Discrete(3), gym.spaces.Box(-1, 1, (2,), np.float32)])
def test_mean_kl_and_entropy(space):
    me, p1, p2 = side("A", [1, 2, 3], 0, space), side("B", [0, 2, 3], 1, space), side("C", [0, 1], 2, space)
    full = np.random.default_rng(0).normal(size=(20, 4))

    def params(s):  # the policy's distribution parameters on its own view of the states
        with th.no_grad():
            out = dist_params(s.learner.policy, th.as_tensor(s.inputs(full), dtype=th.float32))
        return tuple(np.broadcast_to(x.numpy().astype(np.float64), out[0].shape) for x in out)

    k1, k2 = kl_by_formula(params(p1), params(me)).mean(), kl_by_formula(params(p2), params(me)).mean()
    assert k1 > 0 and k2 > 0 and k1 != pytest.approx(k2)
    assert mean_kl(me, [p1], full) == pytest.approx(k1, rel=1e-4)
    assert mean_kl(me, [p1, p2], full) == pytest.approx((k1 + k2) / 2, rel=1e-4)
    if isinstance(space, gym.spaces.Discrete):  # the direction: KL(partner || me), not KL(me || partner)
        # (the Gaussians here share std 1, for which the KL is symmetric)
        assert mean_kl(me, [p1], full) != pytest.approx(kl_by_formula(params(me), params(p1)).mean(), rel=1e-3)
    assert entropy(me, full) == pytest.approx(entropy_by_formula(params(me)).mean(), rel=1e-4)


def test_greedy_actions_are_argmax_of_own_view():
    me = side("A", [1, 3], 0, gym.spaces.Discrete(3))
    full = np.random.default_rng(1).normal(size=(30, 4))
    with th.no_grad():
        logits = me.learner.policy.get_distribution(th.as_tensor(full[:, [1, 3]], dtype=th.float32)).distribution.logits
    np.testing.assert_array_equal(greedy_actions(me, full), logits.argmax(-1).numpy())
    assert len(set(greedy_actions(me, full))) > 1
