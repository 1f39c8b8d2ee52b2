"""The linear feature baseline and VPG running through SB3's own learn()."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import StopTrainingOnMaxEpisodes
from stable_baselines3.common.vec_env import DummyVecEnv

from copier_run.control.learners.pg import EpisodeReturns, VPG, LinearFeatureBaseline

th.set_num_threads(1)


def ridge_features(obs, t):
    """The baseline's features, written out independently of the package."""
    o = np.clip(np.asarray(obs, dtype=np.float64), -10.0, 10.0)
    s = np.asarray(t, dtype=np.float64)[:, None] / 100.0
    return np.hstack([o, o * o, s, s * s, s * s * s, np.ones((len(o), 1))])


def ridge_solution(obs, t, y, reg):
    x = ridge_features(obs, t)
    return np.linalg.solve(x.T @ x + reg * np.eye(x.shape[1]), x.T @ np.asarray(y, dtype=np.float64))


def test_predict_is_zero_before_any_fit():
    b = LinearFeatureBaseline()
    obs = np.random.default_rng(0).normal(size=(7, 3))
    out = b.predict(obs, np.arange(7))
    assert out.shape == (7,)
    assert np.all(out == 0.0)
    assert b.coeffs is None


@pytest.mark.parametrize("reg", [1e-5, 1e-1])
def test_fit_matches_closed_form_ridge(reg):
    rng = np.random.default_rng(1)
    n, d = 200, 3
    obs = rng.normal(scale=6.0, size=(n, d))  # some entries beyond +-10 are clipped
    obs[:5, 0] = [25.0, -30.0, 11.0, -10.5, 40.0]
    t = rng.integers(0, 300, size=n)
    y = 2.0 * obs[:, 0] - obs[:, 1] ** 2 + 0.5 * t / 100.0 + rng.normal(size=n)
    b = LinearFeatureBaseline(reg)
    b.fit(obs, t, y)
    w = ridge_solution(obs, t, y, reg)
    assert b.coeffs.shape == (2 * d + 4,)
    np.testing.assert_allclose(b.coeffs, w, rtol=1e-6, atol=1e-8)
    # predictions on new points (clipping applies there too)
    obs2 = rng.normal(scale=8.0, size=(20, d))
    t2 = rng.integers(0, 500, size=20)
    np.testing.assert_allclose(b.predict(obs2, t2), ridge_features(obs2, t2) @ w, rtol=1e-6, atol=1e-8)


def test_fit_recovers_an_exact_linear_target_in_the_features():
    rng = np.random.default_rng(2)
    obs = rng.uniform(-3, 3, size=(300, 2))
    t = rng.integers(0, 200, size=300)
    w_true = np.array([1.0, -2.0, 0.5, 0.25, 3.0, -1.0, 2.0, 4.0])
    y = ridge_features(obs, t) @ w_true
    b = LinearFeatureBaseline(1e-10)
    b.fit(obs, t, y)
    np.testing.assert_allclose(b.predict(obs, t), y, atol=1e-5)


def test_clipping_makes_large_observations_equivalent():
    b = LinearFeatureBaseline()
    rng = np.random.default_rng(3)
    obs = rng.normal(size=(50, 1))
    b.fit(obs, np.arange(50), rng.normal(size=50))
    p = b.predict(np.array([[10.0], [1e6], [-10.0], [-1e6]]), np.array([3, 3, 3, 3]))
    assert p[0] == pytest.approx(p[1]) and p[2] == pytest.approx(p[3])


# --------------------------------------------------------------------------- VPG.learn()
def cartpole_vec(n_envs=2, max_episode_steps=None):
    kw = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    return DummyVecEnv([lambda: gym.make("CartPole-v1", **kw) for _ in range(n_envs)])


def discounted(rewards, gamma):
    out, g = np.zeros(len(rewards)), 0.0
    for k in range(len(rewards) - 1, -1, -1):
        g = rewards[k] + gamma * g
        out[k] = g
    return out


def test_episode_returns_wait_for_episodes_that_span_rollouts():
    # One env, episodes of lengths 5 and 7, cut into rollouts of 4 steps: every finished episode's
    # steps come back once, with returns computed over the whole episode.
    gamma, lengths = 0.9, [5, 7]
    rng = np.random.default_rng(0)
    rewards = rng.normal(size=sum(lengths))
    starts = np.zeros(sum(lengths), dtype=np.float32)
    starts[0] = starts[5] = 1
    obs = np.arange(sum(lengths), dtype=float)[:, None]
    t = np.concatenate([np.arange(n) for n in lengths])
    tracker = EpisodeReturns(gamma)
    got = []
    for lo in range(0, 12, 4):
        hi = lo + 4
        last_done = np.array([hi == 12])
        sl = slice(lo, hi)
        out = tracker.add(obs[sl, None], t[sl, None], rewards[sl, None], starts[sl, None], last_done)
        got.append(out)
    assert got[0] is None  # nothing finished in steps 0-3
    o1, t1, r1 = got[1]  # the first episode (steps 0-4) ended in the second rollout
    np.testing.assert_array_equal(o1[:, 0], np.arange(5))
    np.testing.assert_array_equal(t1, np.arange(5))
    np.testing.assert_allclose(r1, discounted(rewards[:5], gamma))
    o2, t2, r2 = got[2]
    np.testing.assert_array_equal(o2[:, 0], np.arange(5, 12))
    np.testing.assert_allclose(r2, discounted(rewards[5:], gamma))
    assert tracker.pending[0] == ([], [], [])


def test_baseline_keeps_its_fit_when_no_episode_finished():
    # Fitted only on finished episodes, the baseline never learns from its own bootstrapped values:
    # a batch in which no episode ends leaves the coefficients as they were.
    model = VPG("MlpPolicy", cartpole_vec(1), n_steps=8, seed=0)
    model.baseline.coeffs = np.arange(14, dtype=float)
    starts = np.zeros((8, 1), dtype=np.float32)
    model.after_rollout(np.zeros((8, 4)), np.arange(8), np.ones((8, 1)), starts, np.array([False]))
    np.testing.assert_array_equal(model.baseline.coeffs, np.arange(14, dtype=float))
    assert len(model.episodes.pending[0][0]) == 8  # the steps wait for their episode to end


def test_vpg_learn_runs_sb3_loop_and_fits_the_baseline():
    n_steps, n_envs = 16, 2
    model = VPG("MlpPolicy", cartpole_vec(n_envs), n_steps=n_steps, seed=0,
                policy_kwargs=dict(net_arch=dict(pi=[8], vf=[])))
    calls = []
    orig = model.after_rollout

    def spy(obs, t, rewards, starts, last_done):
        calls.append((obs.copy(), t.copy(), rewards.copy(), starts.copy(), last_done.copy(),
                      None if model.baseline.coeffs is None else model.baseline.coeffs.copy()))
        orig(obs, t, rewards, starts, last_done)

    model.after_rollout = spy
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=2 * n_steps * n_envs)

    assert model.num_timesteps == 2 * n_steps * n_envs
    assert model._n_updates == 2
    assert len(calls) == 2
    assert model.baseline.coeffs is not None
    assert any(not th.equal(a, b) for a, b in zip(before, model.policy.parameters()))

    buf = model.rollout_buffer
    assert buf.generator_ready  # train() flattened the buffer env-major: (E * T, 1)

    def step_major(x):  # back to SB3's (T, E) order, flattened
        return x.reshape(n_envs, n_steps).T.reshape(-1)

    obs, t, rewards, starts, last_done, prev = calls[-1]
    np.testing.assert_allclose(obs, buf.observations.reshape(n_envs, n_steps, -1).swapaxes(0, 1).reshape(-1, 4))
    # the baseline is refitted on the episodes finished in the last batch (whole-episode returns)
    tracker = EpisodeReturns(model.gamma)
    for c in calls:
        n = len(c[1]) // n_envs
        done = tracker.add(c[0].reshape(n, n_envs, -1), c[1].reshape(n, n_envs), c[2], c[3], c[4])
    assert done is not None
    np.testing.assert_allclose(model.baseline.coeffs, ridge_solution(*done, 1e-5), rtol=1e-5, atol=1e-6)
    # the second batch's values are the prediction of the baseline fitted on the first batch
    assert calls[0][5] is None and prev is not None
    np.testing.assert_allclose(step_major(buf.values), ridge_features(obs, t) @ prev, rtol=1e-5, atol=1e-5)

    # the episode-step index that feeds the baseline follows the episodes
    t0 = calls[0][1].reshape(n_steps, n_envs)
    assert np.all(t0[0] == 0)
    t1 = t.reshape(n_steps, n_envs)
    for s in range(1, n_steps):
        np.testing.assert_array_equal(t1[s], np.where(starts[s] == 1, 0, t1[s - 1] + 1))
    assert np.any(starts[1:] == 1), "no episode ended: the t bookkeeping was not exercised"


def test_vpg_learn_truncation_bootstrap_uses_the_baseline():
    # Before the first fit the baseline predicts 0, so every CartPole reward in the first batch must
    # stay exactly 1, truncated steps included (r + gamma * b(s_T) = 1 + 0).
    model = VPG("MlpPolicy", cartpole_vec(2, max_episode_steps=5), n_steps=8, seed=0)
    model.learn(total_timesteps=16)
    assert model.baseline.coeffs is not None
    np.testing.assert_array_equal(model.rollout_buffer.rewards, np.ones((8, 2), dtype=np.float32))


def test_vpg_second_learn_restarts_episode_steps():
    model = VPG("MlpPolicy", cartpole_vec(2, max_episode_steps=5), n_steps=8, seed=0)
    model.learn(total_timesteps=16)
    seen = []
    orig = model.after_rollout
    model.after_rollout = lambda o, t, *rest: (seen.append(t.copy()), orig(o, t, *rest))
    model.learn(total_timesteps=16)  # reset_num_timesteps=True: SB3 resets every env
    t = seen[0].reshape(8, 2)
    assert np.all(t[0] == 0)
    assert t.max() <= 4  # max_episode_steps=5: t runs 0..4


def test_vpg_learn_user_callback_sees_locals():
    model = VPG("MlpPolicy", cartpole_vec(1, max_episode_steps=5), n_steps=8, seed=0)
    model.learn(total_timesteps=64, callback=StopTrainingOnMaxEpisodes(max_episodes=1))
    assert model.num_timesteps == 5  # stops at the end of the first 5-step episode
