"""Environment construction and exact save/restore of a running environment's state.

A checkpoint taken mid-episode must let a resumed run continue the same episodes, or resuming
would change the results. MuJoCo envs do not pickle their simulator state, so it is read with
``mj_getState`` (the integration state, warm start included); other envs are pickled whole.
"""

from __future__ import annotations

import copy
import pickle
from typing import Any

import gymnasium as gym
import numpy as np

from copier_run.errors import ConfigError


def check_env_id(env_id: str, kwargs: dict[str, Any]) -> gym.Env:
    """Make one env or raise a ConfigError naming ``env.id``; the env needs a flat Box observation."""
    try:
        env = gym.make(env_id, **kwargs)
    except gym.error.Error as exc:  # unregistered id, missing dependency, bad version
        raise ConfigError("env.id", env_id, f"gymnasium cannot make it ({type(exc).__name__}: {_line(exc)})") from None
    except Exception as exc:  # with a valid id, what fails is a keyword (TypeError, ValueError, ...)
        key = "env.kwargs" if kwargs else "env.id"
        raise ConfigError(key, dict(kwargs) if kwargs else env_id, f"gymnasium cannot make it ({type(exc).__name__}: {_line(exc)})") from None
    try:  # some keywords only fail once the env runs
        env.reset(seed=0)
        env.step(env.action_space.sample())
    except Exception as exc:
        env.close()
        key = "env.kwargs" if kwargs else "env.id"
        raise ConfigError(key, dict(kwargs) if kwargs else env_id, f"the env fails to run ({type(exc).__name__}: {_line(exc)})") from None
    space = env.observation_space
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        env.close()
        raise ConfigError("env.id", env_id, f"views need a flat Box observation, got {space}")
    if not isinstance(env.action_space, (gym.spaces.Box, gym.spaces.Discrete)):
        env.close()
        raise ConfigError("env.id", env_id, f"unsupported action space {env.action_space}")
    return env


def _line(exc: Exception) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def make_envs(env_id: str, kwargs: dict[str, Any], n: int, seed: int) -> list[gym.Env]:
    """n independent envs, reset with seeds seed, seed+1, ... (each env then keeps its own RNG)."""
    envs = [gym.make(env_id, **kwargs) for _ in range(n)]
    for i, env in enumerate(envs):
        env.reset(seed=seed + i)
        env.action_space.seed(seed + i)
    return envs


def _time_limit(env: gym.Env) -> gym.wrappers.TimeLimit | None:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, gym.wrappers.TimeLimit):
            return env
        env = env.env
    return None


def get_state(env: gym.Env) -> dict[str, Any]:
    """Everything needed to continue this env's current episode bit for bit."""
    inner = env.unwrapped
    limit = _time_limit(env)
    state: dict[str, Any] = {"elapsed": getattr(limit, "_elapsed_steps", None)}
    if hasattr(inner, "model") and hasattr(inner, "data"):  # a MuJoCo env
        import mujoco

        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        buf = np.empty(mujoco.mj_stateSize(inner.model, spec))
        mujoco.mj_getState(inner.model, inner.data, buf, spec)
        state["mujoco"] = buf
        state["rng"] = copy.deepcopy(inner.np_random.bit_generator.state)
    else:
        state["pickle"] = pickle.dumps(inner)
    return state


def set_state(env: gym.Env, state: dict[str, Any]) -> gym.Env:
    """Restore :func:`get_state` into ``env``; returns the env to use (pickled envs are replaced)."""
    limit = _time_limit(env)
    if "mujoco" in state:
        import mujoco

        inner = env.unwrapped
        mujoco.mj_setState(inner.model, inner.data, state["mujoco"], mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(inner.model, inner.data)
        inner.np_random.bit_generator.state = state["rng"]
    else:
        restored = pickle.loads(state["pickle"])
        holder = env
        while isinstance(holder.env, gym.Wrapper):
            holder = holder.env
        holder.env = restored
    if limit is not None:
        limit._elapsed_steps = state["elapsed"]
    return env
