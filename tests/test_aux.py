"""The CoPiEr auxiliary loss: KL, the gradient it leaves in zero_grad, and convergence to a partner."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from omegaconf import OmegaConf

from copier_run.config import LearnerConfig
from copier_run.control.learners import build
from copier_run.control.learners.aux import AuxOptimizer, Targets, attach, dist_params, kl, log_prob

th.set_num_threads(1)

OBS = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
DISCRETE = gym.spaces.Discrete(3)
BOX = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def cfg(**kw):
    c = OmegaConf.structured(LearnerConfig)
    c.n_envs, c.n_steps, c.net_arch = 2, 8, [16]
    for k, v in kw.items():
        c[k] = v
    return c


def learner(action_space, seed=0, **kw):
    return build(cfg(**kw), OBS, action_space, seed)


# --------------------------------------------------------------------------- kl()
def test_kl_categorical_by_hand():
    p = th.tensor([[0.7, 0.2, 0.1], [1 / 3, 1 / 3, 1 / 3]], dtype=th.float64)
    q = th.tensor([[0.1, 0.3, 0.6], [0.5, 0.25, 0.25]], dtype=th.float64)
    expected = [
        0.7 * np.log(0.7 / 0.1) + 0.2 * np.log(0.2 / 0.3) + 0.1 * np.log(0.1 / 0.6),
        sum(1 / 3 * np.log((1 / 3) / qi) for qi in (0.5, 0.25, 0.25)),
    ]
    # logits are any shift of the log-probabilities
    out = kl((th.log(p) + 5.0,), (th.log(q) - 2.0,))
    assert out.shape == (2,)
    np.testing.assert_allclose(out.numpy(), expected, rtol=1e-10)
    assert kl((th.log(p),), (th.log(p),)).abs().max() < 1e-12


def test_kl_diagonal_gaussian_by_hand():
    m1 = th.tensor([[0.0, 1.0], [2.0, -1.0]], dtype=th.float64)
    s1 = th.tensor([[1.0, 0.5], [2.0, 1.0]], dtype=th.float64)
    m2 = th.tensor([[1.0, 1.0], [0.0, 0.0]], dtype=th.float64)
    s2 = th.tensor([[2.0, 0.5], [1.0, 3.0]], dtype=th.float64)

    def kl1(a, sa, b, sb):
        return np.log(sb / sa) + (sa**2 + (a - b) ** 2) / (2 * sb**2) - 0.5

    expected = [
        kl1(0, 1, 1, 2) + kl1(1, 0.5, 1, 0.5),
        kl1(2, 2, 0, 1) + kl1(-1, 1, 0, 3),
    ]
    out = kl((m1, s1), (m2, s2))
    assert out.shape == (2,)  # summed over action dimensions
    np.testing.assert_allclose(out.numpy(), expected, rtol=1e-10)
    # KL is not symmetric: the order is KL(p || q)
    assert not np.allclose(kl((m2, s2), (m1, s1)).numpy(), expected)


# --------------------------------------------------------------------------- AuxOptimizer gradients
def randomise_head(lrn, scale=1.0, seed=0):
    g = th.Generator().manual_seed(seed)
    with th.no_grad():
        w = lrn.policy.action_net.weight
        w.copy_(th.randn(w.shape, generator=g) * scale)
        if hasattr(lrn.policy, "log_std"):
            lrn.policy.log_std.copy_(th.randn(lrn.policy.log_std.shape, generator=g) * 0.5)


def test_attach_wraps_the_optimizer_once():
    lrn = learner(DISCRETE)
    opt = lrn.policy.optimizer
    assert isinstance(opt, AuxOptimizer) and isinstance(opt.optimizer, th.optim.Optimizer)
    aux2 = attach(lrn.policy, None, 0)  # re-attaching replaces, does not nest
    assert isinstance(lrn.policy.optimizer.optimizer, th.optim.Optimizer)
    assert lrn.policy.optimizer.aux is aux2
    assert lrn.policy.optimizer.param_groups is opt.optimizer.param_groups


@pytest.mark.parametrize("space", [DISCRETE, BOX], ids=["discrete", "box"])
@pytest.mark.parametrize("loss", ["kl", "bc"])
def test_zero_grad_leaves_lam_times_grad_c(space, loss):
    me, partner = learner(space, seed=0), learner(space, seed=1)
    randomise_head(partner, seed=2)
    x = th.randn(32, 3, generator=th.Generator().manual_seed(3))
    with th.no_grad():
        p = dist_params(partner.policy, x)
    if loss == "kl":
        targets = Targets(x, partners=[p])
    else:
        targets = Targets(x, actions=p[0].argmax(-1) if space is DISCRETE else p[0])
    lam = 0.37
    me.aux.set(targets, lam)

    # C by hand, straight from torch.distributions on the policy's own output
    dist = me.policy.get_distribution(x).distribution
    if loss == "kl":
        ref = th.distributions.Categorical(logits=p[0]) if space is DISCRETE else th.distributions.Normal(*p)
        c = th.distributions.kl_divergence(ref, dist)
        c = (c if space is DISCRETE else c.sum(-1)).mean()
    else:
        lp = dist.log_prob(targets.actions)
        c = -(lp if space is DISCRETE else lp.sum(-1)).mean()
    params = [q for q in me.policy.parameters()]
    grads = th.autograd.grad(lam * c, params, allow_unused=True)

    me.policy.optimizer.zero_grad()
    assert me.aux.history == [pytest.approx(float(c.detach()), rel=1e-5)]
    n_checked = 0
    for q, g in zip(params, grads):
        if g is None:  # parameters C does not reach (the value head)
            assert q.grad is None or th.all(q.grad == 0)
        else:
            th.testing.assert_close(q.grad, g, rtol=1e-5, atol=1e-7)
            n_checked += 1
    assert n_checked >= 4
    assert any(g is not None and g.abs().sum() > 0 for g in grads)

    # the RL loss's backward accumulates on top of lam * grad C
    def rl_loss():
        d = me.policy.get_distribution(x).distribution
        return (d.logits if space is DISCRETE else d.loc).pow(2).sum()

    rl_grads = th.autograd.grad(rl_loss(), params, allow_unused=True)
    me.policy.optimizer.zero_grad()
    rl_loss().backward()
    for q, g, h in zip(params, grads, rl_grads):
        if g is not None and h is not None:
            th.testing.assert_close(q.grad, g + h, rtol=1e-5, atol=1e-6)


def _targets(me, partner):
    x = th.randn(16, 3)
    with th.no_grad():
        p = dist_params(partner.policy, x)
    return Targets(x, partners=[p])


@pytest.mark.parametrize("space", [DISCRETE, BOX], ids=["discrete", "box"])
def test_zero_grad_with_lam_zero_or_no_targets_leaves_no_gradient(space):
    me, partner = learner(space, seed=0), learner(space, seed=1)
    randomise_head(partner)
    for targets, lam in [(_targets(me, partner), 0.0), (None, 1.0), (Targets(th.zeros(0, 3), partners=[]), 1.0)]:
        me.aux.set(targets, lam)
        assert not me.aux.active
        # leave stale gradients around; zero_grad must clear them and add nothing
        me.policy.get_distribution(th.randn(4, 3)).distribution.entropy().sum().backward()
        me.policy.optimizer.zero_grad()
        assert all(q.grad is None or th.all(q.grad == 0) for q in me.policy.parameters())
        me.policy.optimizer.zero_grad(set_to_none=False)
        assert all(q.grad is None or th.all(q.grad == 0) for q in me.policy.parameters())
        assert me.aux.history == []


def test_minibatch_samples_the_requested_number_of_targets():
    me, partner = learner(DISCRETE), learner(DISCRETE, seed=1)
    aux = attach(me.policy, minibatch=5, seed=0)
    aux.set(_targets(me, partner), 1.0)
    s = aux.sample()
    assert len(s) == 5 and s.partners[0][0].shape == (5, 3)
    # rows stay aligned: the sampled partner logits are the ones of the sampled states
    with th.no_grad():
        np.testing.assert_allclose(dist_params(partner.policy, s.obs)[0].numpy(), s.partners[0][0].numpy(), atol=1e-6)


# --------------------------------------------------------------------------- convergence to a frozen partner
@pytest.mark.parametrize("space", [DISCRETE, BOX], ids=["discrete", "box"])
@pytest.mark.parametrize("loss", ["kl", "bc"])
def test_policy_converges_to_a_frozen_partner(space, loss):
    """With lam large and the partner frozen, the action distribution converges to the partner's."""
    th.manual_seed(0)
    me = learner(space, seed=0, ortho_init=False)
    partner = learner(space, seed=1, ortho_init=False, log_std_init=-0.5)
    randomise_head(partner, scale=1.5 if space is DISCRETE else 0.4, seed=4)
    x = th.randn(64, 3, generator=th.Generator().manual_seed(5))
    with th.no_grad():
        p = dist_params(partner.policy, x)
        start = dist_params(me.policy, x)
        k0 = float(kl(p, start).mean())
    frozen = [q.detach().clone() for q in partner.policy.parameters()]
    if loss == "kl":
        targets = Targets(x, partners=[tuple(t.clone() for t in p)])
    else:
        targets = Targets(x, actions=p[0].argmax(-1) if space is DISCRETE else p[0].clone())
    me.aux.set(targets, 10.0)
    opt = me.policy.optimizer
    for _ in range(300):
        opt.zero_grad()  # lam * grad C only: no RL loss
        opt.step()
    with th.no_grad():
        own = dist_params(me.policy, x)
        k1 = float(kl(p, own).mean())
    assert all(th.equal(a, b) for a, b in zip(frozen, partner.policy.parameters()))
    assert len(me.aux.history) == 300
    assert me.aux.history[-1] < me.aux.history[0]
    if loss == "kl":
        assert k0 > 0.05, "the partner must start far from the policy for the test to mean anything"
        assert k1 < 1e-3
    elif space is DISCRETE:
        assert not th.equal(start[0].argmax(-1), p[0].argmax(-1)), "the modes must differ at the start"
        assert th.equal(own[0].argmax(-1), p[0].argmax(-1))
    else:
        assert (start[0] - p[0]).abs().max() > 0.5
        err = (own[0] - p[0]).abs()
        assert err.max() < 0.05 and err.mean() < 0.02  # the mean (mode) matches the partner's mean


def test_log_prob_matches_distribution_for_discrete_and_box():
    for space in (DISCRETE, BOX):
        lrn = learner(space)
        x = th.randn(5, 3)
        with th.no_grad():
            d = lrn.policy.get_distribution(x)
            a = d.sample()
            np.testing.assert_allclose(log_prob(lrn.policy, x, a.float()).numpy(), d.log_prob(a).numpy(), atol=1e-6)
