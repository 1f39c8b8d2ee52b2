"""Batched collection: the numpy actor, the collector's bookkeeping, evaluation and the SB3 buffer."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from omegaconf import OmegaConf

from copier_run.config import LearnerConfig
from copier_run.control.envs import make_envs
from copier_run.control.learners import build
from copier_run.control.learners.aux import dist_params
from copier_run.control.rollout import Collector, NumpyActor, evaluate, to_buffer
from copier_run.control.views import View, ViewInput

th.set_num_threads(1)

DISCRETE = gym.spaces.Discrete(3)
BOX = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def lcfg(**kw):
    c = OmegaConf.structured(LearnerConfig)
    c.n_envs, c.n_steps, c.net_arch, c.batch_size = 2, 8, [16, 8], 16
    for k, v in kw.items():
        c[k] = v
    return c


def make_learner(obs_dim, space, seed=0, gamma=None, **kw):
    obs_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
    if gamma is not None:
        kw["gamma"] = gamma
    lrn = build(lcfg(**kw), obs_space, space, seed)
    with th.no_grad():  # spread the action distribution so that the checks are not near-trivial
        g = th.Generator().manual_seed(seed + 7)
        lrn.policy.action_net.weight.copy_(th.randn(lrn.policy.action_net.weight.shape, generator=g))
        lrn.policy.action_net.bias.copy_(th.randn(lrn.policy.action_net.bias.shape, generator=g) * 0.3)
    return lrn


# --------------------------------------------------------------------------- NumpyActor
@pytest.mark.parametrize("activation", ["tanh", "relu"])
@pytest.mark.parametrize("algo", ["pg", "ppo"])
def test_numpy_actor_matches_torch_policy_discrete(activation, algo):
    lrn = make_learner(5, DISCRETE, activation=activation, algo=algo)
    actor = NumpyActor(lrn.policy)
    obs = np.random.default_rng(0).normal(scale=2.0, size=(64, 5)).astype(np.float32)
    with th.no_grad():
        (logits,) = dist_params(lrn.policy, th.as_tensor(obs))
    out = actor.params(obs)
    assert out.shape == (64, 3)
    # SB3's Categorical normalises its logits; compare up to the per-row shift
    np.testing.assert_allclose(out - out.max(-1, keepdims=True), (logits - logits.max(-1, keepdim=True)[0]).numpy(),
                               atol=1e-5)
    with th.no_grad():
        raw = lrn.policy.action_net(lrn.policy.mlp_extractor.forward_actor(th.as_tensor(obs)))
    np.testing.assert_allclose(out, raw.numpy(), atol=1e-5)
    np.testing.assert_array_equal(actor.act(obs, np.random.default_rng(0), deterministic=True), logits.argmax(-1).numpy())


@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_numpy_actor_matches_torch_policy_continuous(activation):
    lrn = make_learner(4, BOX, activation=activation, log_std_init=-0.7)
    with th.no_grad():
        lrn.policy.log_std.copy_(th.tensor([-0.7, 0.3]))
    actor = NumpyActor(lrn.policy)
    obs = np.random.default_rng(1).normal(scale=2.0, size=(64, 4)).astype(np.float32)
    with th.no_grad():
        mean, std = dist_params(lrn.policy, th.as_tensor(obs))
    np.testing.assert_allclose(actor.params(obs), mean.numpy(), atol=1e-5)
    np.testing.assert_allclose(np.broadcast_to(actor.std, (64, 2)), std.numpy(), atol=1e-5)
    np.testing.assert_allclose(actor.std, np.exp([-0.7, 0.3]), rtol=1e-6)
    np.testing.assert_allclose(actor.act(obs, np.random.default_rng(0), deterministic=True), mean.numpy(), atol=1e-5)


def test_numpy_actor_is_a_snapshot():
    lrn = make_learner(3, DISCRETE)
    actor = NumpyActor(lrn.policy)
    obs = np.ones((2, 3))
    before = actor.params(obs)
    with th.no_grad():
        for p in lrn.policy.parameters():
            p.add_(1.0)
    np.testing.assert_array_equal(actor.params(obs), before)


def test_numpy_actor_categorical_sampling_frequencies():
    lrn = make_learner(3, DISCRETE, seed=2)
    actor = NumpyActor(lrn.policy)
    obs = np.tile(np.array([[0.3, -0.2, 0.4]]), (40_000, 1))
    with th.no_grad():
        probs = th.softmax(dist_params(lrn.policy, th.as_tensor(obs[:1], dtype=th.float32))[0], -1)[0].numpy()
    assert probs.min() > 0.05 and probs.max() - probs.min() > 0.1  # a distribution worth checking
    a = actor.act(obs, np.random.default_rng(123))
    assert a.shape == (40_000,) and set(np.unique(a)) <= {0, 1, 2}
    freq = np.bincount(a, minlength=3) / len(a)
    np.testing.assert_allclose(freq, probs, atol=0.012)  # ~5 standard errors


def test_numpy_actor_gaussian_sampling_moments():
    lrn = make_learner(3, BOX, seed=3)
    with th.no_grad():
        lrn.policy.log_std.copy_(th.tensor([-1.0, 0.5]))
    actor = NumpyActor(lrn.policy)
    obs = np.tile(np.array([[0.2, 0.1, -0.3]]), (40_000, 1))
    with th.no_grad():
        mean, std = dist_params(lrn.policy, th.as_tensor(obs[:1], dtype=th.float32))
    a = actor.act(obs, np.random.default_rng(7))
    assert a.shape == (40_000, 2)
    # raw samples: not clipped to the action bounds
    assert (np.abs(a) > 1).any()
    np.testing.assert_allclose(a.mean(0), mean[0].numpy(), atol=0.04)
    np.testing.assert_allclose(a.std(0), std[0].numpy(), rtol=0.03)


# --------------------------------------------------------------------------- Collector
class Recorder(gym.Wrapper):
    """Records every reset observation and step result of one env."""

    def __init__(self, env, log):
        super().__init__(env)
        self.log = log

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self.log.append(("reset", np.array(obs, dtype=np.float64)))
        return obs, info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.log.append(("step", np.array(obs, dtype=np.float64), float(r), term, trunc, action))
        return obs, r, term, trunc, info


class ShapedReward(gym.Wrapper):
    """CartPole with a reward that varies from step to step, so that sums are informative."""

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        return obs, float(r) + float(np.round(obs[0] * 10, 3)), term, trunc, info


def recorded_cartpole(n, seed, max_episode_steps=None):
    kw = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    envs = make_envs("CartPole-v1", kw, n, seed)
    logs = [[] for _ in range(n)]
    return [Recorder(ShapedReward(e), log) for e, log in zip(envs, logs)], logs


def random_act(full, rng):
    return rng.integers(0, 2, size=len(full))


def test_collect_shapes_and_bookkeeping_against_the_envs():
    envs, logs = recorded_cartpole(2, seed=0, max_episode_steps=9)
    col = Collector(envs, envs[0].action_space, seed=1)
    col.reset(seed=50)
    n_steps = 40
    r = col.collect(n_steps, random_act)
    assert r.full_obs.shape == (n_steps, 2, 4)
    assert r.actions.shape == (n_steps, 2)
    assert r.rewards.shape == r.episode_starts.shape == r.t.shape == (n_steps, 2)
    assert r.last_full_obs.shape == (2, 4) and r.last_t.shape == r.last_done.shape == (2,)
    assert r.n == 2 * n_steps
    assert r.flat_full_obs().shape == (2 * n_steps, 4) and r.flat_actions().shape == (2 * n_steps,)

    # rebuild each env's history from what the env itself returned
    expected_returns = []
    per_env = []
    for i, log in enumerate(logs):
        # make_envs reset the env before the recorder was put around it: log[0] is the collector's reset
        assert log[0][0] == "reset"
        np.testing.assert_array_equal(r.full_obs[0, i], log[0][1])
        events = log[1:]
        per_env.append(events)
    ended_at = {}
    for i, events in enumerate(per_env):
        k, t, ret = 0, 0, 0.0
        for s in range(n_steps):
            ev = events[k]
            assert ev[0] == "step"
            assert ev[5] == r.actions[s, i]
            assert r.rewards[s, i] == ev[2]
            assert r.t[s, i] == t
            ret += ev[2]
            k += 1
            if ev[3] or ev[4]:
                ended_at.setdefault(s, []).append((i, ret))
                nxt = events[k][1]
                assert events[k][0] == "reset"
                k += 1
                t, ret = 0, 0.0
            else:
                nxt = ev[1]
                t += 1
            if s + 1 < n_steps:
                np.testing.assert_array_equal(r.full_obs[s + 1, i], nxt)
                assert r.episode_starts[s + 1, i] == float(ev[3] or ev[4])
            else:
                np.testing.assert_array_equal(r.last_full_obs[i], nxt)
                assert r.last_done[i] == bool(ev[3] or ev[4])
                assert r.last_t[i] == t
    for s in sorted(ended_at):
        expected_returns += [ret for _, ret in sorted(ended_at[s])]

    assert np.all(r.episode_starts[0] == 1) and np.all(r.t[0] == 0)
    # t resets to 0 exactly where an episode starts, and counts up otherwise
    for s in range(1, n_steps):
        np.testing.assert_array_equal(r.t[s], np.where(r.episode_starts[s] == 1, 0, r.t[s - 1] + 1))
    assert len(expected_returns) >= 4
    np.testing.assert_allclose(r.episode_returns, expected_returns)


def test_collect_records_time_limit_truncations():
    envs, logs = recorded_cartpole(2, seed=3, max_episode_steps=6)
    col = Collector(envs, envs[0].action_space, seed=0)
    col.reset(seed=10)
    r = col.collect(20, lambda full, rng: np.zeros(len(full), dtype=np.int64) + (full[:, 2] > 0))
    assert r.truncations, "a 6-step limit must truncate some episodes"
    for step, i, final, t_final in r.truncations:
        assert t_final == 6 and r.t[step, i] == 5
        if step + 1 < 20:
            assert r.episode_starts[step + 1, i] == 1
        else:
            assert r.last_done[i]
        # the final state is the one the env returned, not the reset state that follows
        assert not np.allclose(final, r.full_obs[step + 1, i] if step + 1 < 20 else r.last_full_obs[i])
        finals = [ev[1] for ev in logs[i] if ev[0] == "step" and ev[4]]
        assert any(np.array_equal(final, f) for f in finals)
    assert len(r.episode_returns) >= len(r.truncations)


def test_collect_continues_episodes_across_rollouts():
    envs, _ = recorded_cartpole(2, seed=0)
    col = Collector(envs, envs[0].action_space, seed=4)
    col.reset(seed=0)
    r1 = col.collect(7, random_act)
    r2 = col.collect(7, random_act)
    np.testing.assert_array_equal(r2.full_obs[0], r1.last_full_obs)
    np.testing.assert_array_equal(r2.t[0], r1.last_t)
    np.testing.assert_array_equal(r2.episode_starts[0], r1.last_done.astype(np.float32))


def test_collect_continuous_stores_raw_actions_and_clips_what_the_env_gets():
    envs = make_envs("Pendulum-v1", {}, 2, 0)
    log = []
    envs = [Recorder(envs[0], log), envs[1]]
    col = Collector(envs, envs[0].action_space, seed=0)
    col.reset(seed=0)
    r = col.collect(5, lambda full, rng: np.full((len(full), 1), 5.0))
    assert r.actions.shape == (5, 2, 1)
    assert np.all(r.actions == 5.0)
    sent = [ev[5] for ev in log if ev[0] == "step"]
    assert len(sent) == 5 and all(np.allclose(a, 2.0) for a in sent)  # Pendulum's bound is 2


def test_collector_state_roundtrip():
    envs, _ = recorded_cartpole(2, seed=0)
    col = Collector(envs, envs[0].action_space, seed=4)
    col.reset(seed=0)
    col.collect(5, random_act)
    s = col.state()
    u1 = col.rng.random(3)
    col.t[:] = 99
    col.set_state(s)
    np.testing.assert_array_equal(col.t, s["t"])
    np.testing.assert_array_equal(col.rng.random(3), u1)


# --------------------------------------------------------------------------- evaluate
def greedy_cartpole_actor(seed=0):
    lrn = make_learner(4, gym.spaces.Discrete(2), seed=seed)
    actor = NumpyActor(lrn.policy)
    return lambda obs: actor.act(obs, None, deterministic=True)


def test_evaluate_returns_one_return_per_episode_independent_of_batching():
    act = greedy_cartpole_actor(seed=5)
    episodes, seed = 5, 1000
    out, steps = evaluate(make_envs("CartPole-v1", {}, 2, 0), act, episodes, seed, gym.spaces.Discrete(2))
    assert out.shape == (episodes,)
    # the same episodes one by one: episode j reset with seed + j
    env = gym.make("CartPole-v1")
    expected, total = [], 0
    for j in range(episodes):
        o, _ = env.reset(seed=seed + j)
        ret, done = 0.0, False
        while not done:
            o, rew, term, trunc, _ = env.step(int(act(o[None])[0]))
            ret += rew
            total += 1
            done = term or trunc
        expected.append(ret)
    np.testing.assert_array_equal(out, expected)
    assert steps == total
    assert len(set(expected)) > 1  # the seeds give different episodes

    out3, steps3 = evaluate(make_envs("CartPole-v1", {}, 3, 99), act, episodes, seed, gym.spaces.Discrete(2))
    np.testing.assert_array_equal(out3, out)
    assert steps3 == steps


def test_evaluate_is_deterministic_for_a_fixed_seed():
    lrn = make_learner(4, gym.spaces.Discrete(2), seed=1)
    actor = NumpyActor(lrn.policy)

    def run(seed):
        rng = np.random.default_rng(0)
        return evaluate(make_envs("CartPole-v1", {}, 2, 0), lambda o: actor.act(o, rng), 4, seed, gym.spaces.Discrete(2))

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]
    assert not np.array_equal(a[0], c[0])


def test_evaluate_fewer_episodes_than_envs():
    out, steps = evaluate(make_envs("CartPole-v1", {}, 4, 0), greedy_cartpole_actor(), 2, 0, gym.spaces.Discrete(2))
    assert out.shape == (2,) and steps == out.sum()  # CartPole: reward 1 per step


# --------------------------------------------------------------------------- to_buffer
def features(obs, t):
    o = np.clip(obs.astype(np.float64), -10, 10)
    s = t.astype(np.float64)[:, None] / 100
    return np.hstack([o, o**2, s, s**2, s**3, np.ones((len(o), 1))])


def test_to_buffer_pg_advantages_are_discounted_returns_minus_baseline():
    T, E, gamma = 30, 2, 0.9
    view = View("A", (1, 2, 3), 4)
    inputs = ViewInput(view)
    lrn = make_learner(3, gym.spaces.Discrete(2), seed=0, gamma=gamma, n_steps=T, n_envs=E)
    rng = np.random.default_rng(0)
    lrn.model.baseline.fit(rng.normal(size=(50, 3)), rng.integers(0, 20, 50), rng.normal(3.0, 2.0, 50))
    w = lrn.model.baseline.coeffs.copy()

    envs = make_envs("CartPole-v1", {"max_episode_steps": 12}, E, 0)
    col = Collector(envs, envs[0].action_space, seed=0)
    col.reset(seed=0)
    actor = NumpyActor(lrn.policy)
    r = col.collect(T, lambda full, g: actor.act(inputs(full), g))
    assert r.truncations and len(r.episode_returns) > len(r.truncations), "need truncations and terminations"

    def b(full, t):
        return features(full[:, [1, 2, 3]], np.asarray(t)) @ w

    values = b(r.full_obs.reshape(-1, 4), r.t.reshape(-1)).reshape(T, E)
    rewards = r.rewards.copy()
    for step, i, final, t_final in r.truncations:
        rewards[step, i] += gamma * b(final[None], [t_final])[0]
    returns = np.zeros((T, E))
    nxt = np.where(r.last_done, 0.0, b(r.last_full_obs, r.last_t))
    for s in reversed(range(T)):
        cont = 1.0 - (r.last_done.astype(float) if s == T - 1 else r.episode_starts[s + 1])
        nxt = rewards[s] + gamma * cont * nxt
        returns[s] = nxt

    ts0 = lrn.model.num_timesteps
    to_buffer(lrn, r, inputs)
    buf = lrn.model.rollout_buffer
    assert buf.full and buf.pos == T
    np.testing.assert_allclose(buf.values, values, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(buf.returns, returns, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(buf.observations, inputs(r.full_obs).astype(np.float32))
    np.testing.assert_array_equal(buf.actions[..., 0], r.actions)
    np.testing.assert_array_equal(buf.episode_starts, r.episode_starts)
    with th.no_grad():
        d = lrn.policy.get_distribution(th.as_tensor(inputs(r.full_obs).reshape(-1, 3), dtype=th.float32))
        lp = d.log_prob(th.as_tensor(r.actions.reshape(-1))).numpy().reshape(T, E)
    np.testing.assert_allclose(buf.log_probs, lp, atol=1e-5)
    assert lrn.model.num_timesteps == ts0 + T * E
    # the baseline is refitted (for the next batch) on the un-bootstrapped returns of the episodes
    # that ended inside this rollout (the rollout starts at fresh resets, so they are whole)
    rows, targets = [], []
    for e in range(E):
        begin = 0
        for s in range(T):
            ended = r.last_done[e] if s == T - 1 else r.episode_starts[s + 1, e] == 1
            if ended:
                g, ret = 0.0, []
                for k in range(s, begin - 1, -1):
                    g = r.rewards[k, e] + gamma * g
                    ret.append(g)
                rows += [(k, e) for k in range(begin, s + 1)]
                targets += ret[::-1]
                begin = s + 1
    assert rows and len(rows) < T * E
    steps_, envs_ = zip(*rows)
    x = features(inputs(r.full_obs)[list(steps_), list(envs_)], r.t[list(steps_), list(envs_)])
    w_new = np.linalg.solve(x.T @ x + 1e-5 * np.eye(x.shape[1]), x.T @ np.asarray(targets))
    np.testing.assert_allclose(lrn.model.baseline.coeffs, w_new, rtol=1e-4, atol=1e-5)


def test_to_buffer_then_train_updates_the_policy():
    T, E = 16, 2
    inputs = ViewInput(View("full", (0, 1, 2, 3), 4))
    lrn = make_learner(4, gym.spaces.Discrete(2), seed=0, n_steps=T, n_envs=E)
    envs = make_envs("CartPole-v1", {}, E, 0)
    col = Collector(envs, envs[0].action_space, seed=0)
    col.reset(seed=0)
    actor = NumpyActor(lrn.policy)
    to_buffer(lrn, col.collect(T, lambda full, g: actor.act(inputs(full), g)), inputs)
    before = actor.params(np.ones((1, 4)))
    lrn.model.train()
    assert lrn.model._n_updates == 1
    assert not np.allclose(NumpyActor(lrn.policy).params(np.ones((1, 4))), before)
