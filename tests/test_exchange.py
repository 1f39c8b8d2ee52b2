"""EXCHANGE: who teaches whom in the trajectory exchange (Algorithm 2), and the interactive exchange."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from omegaconf import OmegaConf

from copier_run.control import exchange
from copier_run.config import LearnerConfig
from copier_run.control.exchange import Side, interactive, sampled_return, teacher, trajectory
from copier_run.control.learners import build
from copier_run.control.learners.aux import dist_params
from copier_run.control.rollout import Rollout
from copier_run.control.views import ViewInput, make_views

th.set_num_threads(1)

T, E, D = 3, 2, 6
DISCRETE = gym.spaces.Discrete(3)
BOX = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def fake_rollout(returns, seed, space=DISCRETE):
    rng = np.random.default_rng(seed)
    if isinstance(space, gym.spaces.Discrete):
        actions = rng.integers(0, space.n, size=(T, E))
    else:
        actions = rng.normal(size=(T, E, space.shape[0]))
    return Rollout(
        full_obs=rng.normal(size=(T, E, D)),
        actions=actions,
        rewards=rng.normal(size=(T, E)),
        episode_starts=np.zeros((T, E), np.float32),
        t=np.tile(np.arange(T)[:, None], (1, E)),
        last_full_obs=rng.normal(size=(E, D)),
        last_t=np.full(E, T),
        last_done=np.zeros(E, bool),
        episode_returns=list(returns),
    )


def sides_for(returns_per_view, split="first_second", space=DISCRETE):
    _, views = make_views(split, {"a": None, "b": None, "c": None, "d": None}, D)
    assert len(views) == len(returns_per_view)
    cfg = OmegaConf.structured(LearnerConfig)
    cfg.n_envs, cfg.n_steps, cfg.net_arch = E, T, [8]
    out = []
    for j, (v, rets) in enumerate(zip(views, returns_per_view)):
        inp = ViewInput(v)
        obs_space = gym.spaces.Box(-np.inf, np.inf, (inp.dim,), np.float32)
        lrn = build(cfg, obs_space, space, seed=j)
        with th.no_grad():  # make the policies clearly different
            lrn.policy.action_net.weight.normal_(0, 1.0, generator=th.Generator().manual_seed(10 + j))
        out.append(Side(v.name, lrn, inp, fake_rollout(rets, seed=100 + j, space=space)))
    return out


# --------------------------------------------------------------------------- teacher()
def test_sampled_return_is_mean_of_completed_episodes():
    assert sampled_return(fake_rollout([1.0, 2.0, 6.0], 0)) == pytest.approx(3.0)
    assert np.isnan(sampled_return(fake_rollout([], 0)))


@pytest.mark.parametrize(
    "returns, expected",
    [
        (([10.0, 20.0], [14.0]), "A"),  # 15 > 14
        (([-100.0], [-50.0, -60.0]), "B"),  # -55 > -100
        (([5.0], [5.0]), None),  # tie
        (([4.0, 6.0], [5.0]), None),  # tie of the means
        (([], [3.0]), None),  # A completed no episode
        (([3.0], []), None),  # B completed no episode
        (([], []), None),
    ],
)
def test_teacher_two_views(returns, expected):
    sides = sides_for(returns)
    best = teacher(sides)
    assert (best.name if best is not None else None) == expected


@pytest.mark.parametrize(
    "returns, expected",
    [
        (([1.0], [3.0], [2.0]), "B"),
        (([1.0], [1.0], [2.0]), "C"),  # a tie among the worse views does not matter
        (([3.0], [3.0], [2.0]), None),  # tie for the best
        (([3.0], [4.0], []), None),
    ],
)
def test_teacher_three_views(returns, expected):
    best = teacher(sides_for(returns, split="thirds"))
    assert (best.name if best is not None else None) == expected


# --------------------------------------------------------------------------- trajectory()
@pytest.mark.parametrize("returns, best, worse", [(([2.0], [1.0]), "A", "B"), (([0.0], [1.0, 3.0]), "B", "A")])
def test_trajectory_gives_demonstrations_only_to_the_worse_view(returns, best, worse):
    sides = sides_for(returns)
    by = {s.name: s for s in sides}
    targets, name = trajectory(sides, "bc")
    assert name == best
    assert set(targets) == {worse}
    tg = targets[worse]
    full = by[best].rollout.full_obs.reshape(-1, D)
    # the worse view's projection of the teacher's states ...
    np.testing.assert_allclose(tg.obs.numpy(), full[:, list(by[worse].inputs.view.indices)].astype(np.float32))
    assert tg.obs.shape == (T * E, by[worse].inputs.dim)
    # ... labelled with the teacher's actions
    np.testing.assert_array_equal(tg.actions.numpy(), by[best].rollout.actions.reshape(-1))
    assert tg.partners is None
    # the worse view's own rollout is not what it imitates
    assert not np.allclose(tg.obs.numpy(), by[worse].inputs(by[worse].rollout.full_obs).reshape(T * E, -1))


def test_trajectory_box_actions_are_float_demonstrations():
    sides = sides_for(([1.0], [5.0]), space=BOX)
    targets, name = trajectory(sides, "bc")
    assert name == "B" and set(targets) == {"A"}
    a = targets["A"].actions
    assert a.dtype == th.float32 and a.shape == (T * E, 2)
    np.testing.assert_allclose(a.numpy(), sides[1].rollout.actions.reshape(-1, 2).astype(np.float32))


def test_trajectory_kl_uses_the_teachers_distribution_on_its_own_states():
    sides = sides_for(([9.0], [1.0]))
    a, b = sides
    targets, name = trajectory(sides, "kl")
    assert name == "A" and set(targets) == {"B"}
    full = a.rollout.full_obs.reshape(-1, D)
    with th.no_grad():
        expected = dist_params(a.learner.policy, th.as_tensor(full[:, list(a.inputs.view.indices)], dtype=th.float32))
    (lab,) = targets["B"].partners
    th.testing.assert_close(lab[0], expected[0])
    np.testing.assert_allclose(targets["B"].obs.numpy(), full[:, list(b.inputs.view.indices)].astype(np.float32))
    assert not lab[0].is_inference()


def test_trajectory_three_views_every_worse_view_gets_the_teachers_demonstrations():
    sides = sides_for(([1.0], [7.0], [2.0]), split="thirds")
    targets, name = trajectory(sides, "bc")
    assert name == "B"
    assert set(targets) == {"A", "C"}
    full = sides[1].rollout.full_obs.reshape(-1, D)
    for s in (sides[0], sides[2]):
        np.testing.assert_allclose(targets[s.name].obs.numpy(), full[:, list(s.inputs.view.indices)].astype(np.float32))
        np.testing.assert_array_equal(targets[s.name].actions.numpy(), sides[1].rollout.actions.reshape(-1))


@pytest.mark.parametrize("returns", [([2.0], [2.0]), ([], [1.0])])
def test_trajectory_no_teacher_no_targets(returns):
    assert trajectory(sides_for(returns), "bc") == ({}, None)


# --------------------------------------------------------------------------- interactive()
@pytest.mark.parametrize("split, k", [("first_second", 2), ("thirds", 3)])
def test_interactive_kl_every_view_gets_every_partners_labels(split, k):
    sides = sides_for([[1.0]] * k, split=split)
    targets = interactive(sides, "kl")
    assert set(targets) == {s.name for s in sides}
    for me in sides:
        tg = targets[me.name]
        full = me.rollout.full_obs.reshape(-1, D)
        np.testing.assert_allclose(tg.obs.numpy(), full[:, list(me.inputs.view.indices)].astype(np.float32))
        partners = [p for p in sides if p is not me]
        assert len(tg.partners) == k - 1
        for lab, p in zip(tg.partners, partners):
            with th.no_grad():
                expected = dist_params(p.learner.policy, th.as_tensor(p.inputs(full), dtype=th.float32))
            th.testing.assert_close(lab[0], expected[0])
            assert not lab[0].is_inference()
        # the labels of different partners differ (the policies differ)
        if k == 3:
            assert not th.allclose(tg.partners[0][0], tg.partners[1][0])


def test_interactive_ignores_returns():
    # every direction, every iteration: even with no completed episodes and unequal returns
    targets = interactive(sides_for(([], [100.0])), "kl")
    assert set(targets) == {"A", "B"}


def test_interactive_bc_imitates_every_partners_most_likely_action():
    # k = 3: each view's targets are its own states once per partner, labelled by that partner
    sides = sides_for(([1.0], [2.0], [3.0]), split="thirds")
    targets = interactive(sides, "bc")
    for me in sides:
        full = me.rollout.full_obs.reshape(-1, D)
        n = len(full)
        partners = [p for p in sides if p is not me]
        tg = targets[me.name]
        assert len(tg) == 2 * n and tg.partners is None
        own = th.as_tensor(me.inputs(full), dtype=th.float32)
        for j, p in enumerate(partners):
            with th.no_grad():
                logits = dist_params(p.learner.policy, th.as_tensor(p.inputs(full), dtype=th.float32))[0]
            th.testing.assert_close(tg.actions[j * n:(j + 1) * n], logits.argmax(-1))
            th.testing.assert_close(tg.obs[j * n:(j + 1) * n], own)
        # the two partners disagree somewhere, so the second half is not a copy of the first
        assert not th.equal(tg.actions[:n], tg.actions[n:])


def test_interactive_bc_box_uses_partner_mean():
    sides = sides_for(([1.0], [2.0]), space=BOX)
    targets = interactive(sides, "bc")
    a, b = sides
    full = a.rollout.full_obs.reshape(-1, D)
    with th.no_grad():
        mean = dist_params(b.learner.policy, th.as_tensor(b.inputs(full), dtype=th.float32))[0]
    th.testing.assert_close(targets["A"].actions, mean)


def test_exchange_dispatch():
    sides = sides_for(([1.0], [4.0]))
    t, name = exchange.exchange("trajectory", sides, "bc")
    assert name == "B" and set(t) == {"A"}
    t, name = exchange.exchange("interactive", sides, "kl")
    assert name is None and set(t) == {"A", "B"}
    assert exchange.exchange("none", sides, "kl") == ({}, None)
