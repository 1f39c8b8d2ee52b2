"""Exact save/restore of a running env (what checkpoints rely on to resume mid-episode)."""

import gymnasium as gym
import numpy as np
import pytest

from copier_run.control.envs import _time_limit, check_env_id, get_state, make_envs, set_state
from copier_run.errors import ConfigError

ENV_IDS = ["Acrobot-v1", "Hopper-v5"]


def actions_for(env, n, seed):
    rng = np.random.default_rng(seed)
    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        return [int(a) for a in rng.integers(0, space.n, n)]
    return [rng.uniform(space.low, space.high).astype(np.float32) * 0.3 for _ in range(n)]


def play(env, actions):
    out = []
    for a in actions:
        o, r, term, trunc, _ = env.step(a)
        out.append((np.array(o), float(r), bool(term), bool(trunc)))
    return out


def assert_same(xs, ys):
    assert len(xs) == len(ys)
    for (o1, r1, te1, tr1), (o2, r2, te2, tr2) in zip(xs, ys):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2 and te1 == te2 and tr1 == tr2


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_get_set_state_roundtrip_into_a_fresh_env(env_id):
    (env,) = make_envs(env_id, {}, 1, seed=3)
    warm = actions_for(env, 20, seed=0)
    play(env, warm)
    state = get_state(env)
    nxt = actions_for(env, 50, seed=1)

    (fresh,) = make_envs(env_id, {}, 1, seed=999)  # another episode entirely
    (unrestored,) = make_envs(env_id, {}, 1, seed=999)
    fresh = set_state(fresh, state)
    assert _time_limit(fresh)._elapsed_steps == 20
    expected = play(env, nxt)
    got = play(fresh, nxt)
    assert_same(got, expected)
    assert _time_limit(fresh)._elapsed_steps == _time_limit(env)._elapsed_steps == 70
    # without the restore the same actions give another trajectory (so the check above can fail)
    assert not np.allclose(play(unrestored, nxt)[-1][0], expected[-1][0])


def env_copy(env_id, state):
    (e,) = make_envs(env_id, {}, 1, seed=12345)
    return set_state(e, state)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_state_is_a_snapshot(env_id):
    """Stepping the original after get_state does not change what the state restores."""
    (env,) = make_envs(env_id, {}, 1, seed=0)
    play(env, actions_for(env, 10, seed=2))
    state = get_state(env)
    nxt = actions_for(env, 30, seed=3)
    a = play(env_copy(env_id, state), nxt)
    play(env, nxt)  # move the original on
    b = play(env_copy(env_id, state), nxt)
    assert_same(a, b)


def test_time_limit_elapsed_steps_restored_truncates_at_the_same_step():
    (env,) = make_envs("Acrobot-v1", {"max_episode_steps": 40}, 1, seed=0)
    play(env, [1] * 25)
    state = get_state(env)
    assert state["elapsed"] == 25
    (fresh,) = make_envs("Acrobot-v1", {"max_episode_steps": 40}, 1, seed=1)
    play(fresh, [0] * 3)
    fresh = set_state(fresh, state)
    out = play(fresh, [1] * 15)
    assert [x[3] for x in out] == [False] * 14 + [True]
    assert_same(out, play(env, [1] * 15))


def test_restored_env_keeps_its_rng_for_the_next_reset():
    # the next episode's initial state comes from the env's RNG, which is part of the state
    for env_id in ("Acrobot-v1", "Hopper-v5"):
        (env,) = make_envs(env_id, {}, 1, seed=5)
        play(env, actions_for(env, 5, seed=0))
        state = get_state(env)
        restored = env_copy(env_id, state)
        np.testing.assert_array_equal(env.reset()[0], restored.reset()[0])


def test_make_envs_seeds_each_env():
    envs = make_envs("Acrobot-v1", {}, 3, seed=10)
    again = make_envs("Acrobot-v1", {}, 3, seed=10)
    obs = [e.unwrapped.state.copy() for e in envs]
    assert not np.allclose(obs[0], obs[1])
    for e, f in zip(envs, again):
        np.testing.assert_array_equal(e.unwrapped.state, f.unwrapped.state)


def test_check_env_id():
    env = check_env_id("Acrobot-v1", {})
    assert isinstance(env.observation_space, gym.spaces.Box)
    with pytest.raises(ConfigError) as exc:
        check_env_id("NoSuchEnv-v0", {})
    assert exc.value.key == "env.id"
    with pytest.raises(ConfigError) as exc:
        check_env_id("FrozenLake-v1", {})  # Discrete observation: no views
    assert exc.value.key == "env.id"
