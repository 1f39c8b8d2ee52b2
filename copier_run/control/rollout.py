"""Batched experience collection: one policy forward per step for all envs, in numpy.

The policy does not change during a rollout, so only the actor runs per step (a few small matrix
products on an (n_envs, d) batch); values and log-probabilities for SB3's buffer are computed once
per rollout, in one torch forward over all its states. ``NumpyActor`` mirrors the SB3 policy's
distribution exactly (tests compare it with the torch policy).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy


class NumpyActor:
    """The acting half of an SB3 MlpPolicy as numpy arrays: a snapshot taken after each update."""

    def __init__(self, policy: ActorCriticPolicy):
        layers = [m for m in policy.mlp_extractor.policy_net if isinstance(m, th.nn.Linear)]
        acts = [m for m in policy.mlp_extractor.policy_net if not isinstance(m, th.nn.Linear)]
        self.relu = bool(acts) and isinstance(acts[0], th.nn.ReLU)
        self.weights = [(m.weight.detach().numpy().T.astype(np.float64), m.bias.detach().numpy().astype(np.float64)) for m in layers]
        head = policy.action_net
        self.head = (head.weight.detach().numpy().T.astype(np.float64), head.bias.detach().numpy().astype(np.float64))
        self.discrete = isinstance(policy.action_space, gym.spaces.Discrete)
        self.std = None if self.discrete else np.exp(policy.log_std.detach().numpy().astype(np.float64))

    def params(self, obs: np.ndarray) -> np.ndarray:
        """Logits (discrete) or Gaussian means (continuous) for a batch of observations."""
        h = np.asarray(obs, dtype=np.float64)
        for w, b in self.weights:
            h = h @ w + b
            h = np.maximum(h, 0) if self.relu else np.tanh(h)
        return h @ self.head[0] + self.head[1]

    def act(self, obs: np.ndarray, rng: np.random.Generator, deterministic: bool = False) -> np.ndarray:
        out = self.params(obs)
        if self.discrete:
            if deterministic:
                return out.argmax(-1)
            p = np.exp(out - out.max(-1, keepdims=True))
            cdf = np.cumsum(p, -1)
            u = rng.random(len(out))[:, None] * cdf[:, -1:]
            return np.minimum((cdf < u).sum(-1), out.shape[-1] - 1)
        if deterministic:
            return out
        return out + self.std * rng.standard_normal(out.shape)


@dataclass
class Rollout:
    """n_steps x n_envs transitions of one policy, with the full states the views were cut from."""

    full_obs: np.ndarray  # (T, E, D) full states at which actions were taken
    actions: np.ndarray  # (T, E) or (T, E, A)
    rewards: np.ndarray  # (T, E)
    episode_starts: np.ndarray  # (T, E) 1 where the state is the first of an episode
    t: np.ndarray  # (T, E) step index within the episode
    last_full_obs: np.ndarray  # (E, D) the state after the last step
    last_t: np.ndarray  # (E,)
    last_done: np.ndarray  # (E,) the last step ended an episode
    #: truncated (time limit) steps: (step, env, final full state, its t), bootstrapped with V
    truncations: list[tuple[int, int, np.ndarray, int]] = field(default_factory=list)
    episode_returns: list[float] = field(default_factory=list)  # undiscounted, completed episodes

    @property
    def n(self) -> int:
        return self.rewards.size

    def flat_full_obs(self) -> np.ndarray:
        return self.full_obs.reshape(-1, self.full_obs.shape[-1])

    def flat_actions(self) -> np.ndarray:
        return self.actions.reshape(self.n, *self.actions.shape[2:])


class Collector:
    """Steps a list of envs in lockstep; keeps their episodes running across rollouts."""

    def __init__(self, envs: list[gym.Env], action_space: gym.Space, seed: int):
        self.envs = envs
        self.rng = np.random.default_rng(seed)
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        if not self.discrete:
            self.low, self.high = action_space.low.astype(np.float64), action_space.high.astype(np.float64)
        e = len(envs)
        self.obs = np.zeros((e, envs[0].observation_space.shape[0]), dtype=np.float64)
        self.t = np.zeros(e, dtype=np.int64)
        self.start = np.ones(e, dtype=np.float32)
        self.ret = np.zeros(e, dtype=np.float64)

    def reset(self, seed: int) -> None:
        for i, env in enumerate(self.envs):
            self.obs[i] = env.reset(seed=seed + i)[0]
        self.t[:] = 0
        self.start[:] = 1
        self.ret[:] = 0

    def collect(self, n_steps: int, act: Callable[[np.ndarray, np.random.Generator], np.ndarray]) -> Rollout:
        """Run ``n_steps`` steps in every env; ``act(full_obs, rng)`` returns the actions.

        The per-env inner loop touches only Python lists: numpy scalar indexing there would cost
        more than the small policy's batched forward pass.
        """
        e, d = self.obs.shape
        full = np.empty((n_steps, e, d), dtype=np.float64)
        rewards = np.empty((n_steps, e), dtype=np.float64)
        starts = np.empty((n_steps, e), dtype=np.float32)
        ts = np.empty((n_steps, e), dtype=np.int64)
        actions = None
        truncs, returns = [], []
        ret, t = self.ret.tolist(), self.t.tolist()
        done = [False] * e
        for step in range(n_steps):
            full[step] = self.obs
            starts[step] = self.start
            ts[step] = t
            a = act(self.obs, self.rng)
            if actions is None:
                actions = np.empty((n_steps, *a.shape), dtype=a.dtype)
            actions[step] = a
            # SB3 stores the raw Gaussian sample and clips only what the env receives.
            env_a = a if self.discrete else np.clip(a, self.low, self.high)
            obs_rows, r_row = [], []
            for i, env in enumerate(self.envs):
                o, r, term, trunc, _ = env.step(env_a[i])
                r_row.append(r)
                ret[i] += r
                if term or trunc:
                    if trunc and not term:
                        truncs.append((step, i, np.asarray(o, dtype=np.float64), t[i] + 1))
                    returns.append(float(ret[i]))
                    ret[i], t[i], done[i] = 0.0, 0, True
                    o = env.reset()[0]
                else:
                    t[i] += 1
                    done[i] = False
                obs_rows.append(o)
            rewards[step] = r_row
            self.obs = np.array(obs_rows, dtype=np.float64)
            self.start = np.array(done, dtype=np.float32)
        self.ret, self.t = np.array(ret, dtype=np.float64), np.array(t, dtype=np.int64)
        return Rollout(full, actions, rewards, starts, ts, self.obs.copy(), self.t.copy(), self.start.astype(bool), truncs, returns)

    def state(self) -> dict:
        return {"obs": self.obs.copy(), "t": self.t.copy(), "start": self.start.copy(), "ret": self.ret.copy(), "rng": self.rng.bit_generator.state}

    def set_state(self, s: dict) -> None:
        self.obs[:], self.t[:], self.start[:], self.ret[:] = s["obs"], s["t"], s["start"], s["ret"]
        self.rng.bit_generator.state = s["rng"]


def evaluate(
    envs: list[gym.Env],
    act: Callable[[np.ndarray], np.ndarray],
    episodes: int,
    seed: int,
    action_space: gym.Space,
) -> tuple[np.ndarray, int]:
    """Undiscounted returns of ``episodes`` episodes batched over ``envs``, and the steps taken.

    Episode j is reset with seed ``seed + j`` and assigned to env j mod len(envs) up front, so the
    result does not depend on which episodes end first (no bias towards short episodes).
    """
    discrete = isinstance(action_space, gym.spaces.Discrete)
    m = len(envs)
    queue = [list(range(i, episodes, m)) for i in range(m)]
    out = np.zeros(episodes)
    live = [i for i in range(m) if queue[i]]
    current = {}
    obs = np.zeros((m, envs[0].observation_space.shape[0]))
    for i in live:
        current[i] = queue[i].pop(0)
        obs[i] = envs[i].reset(seed=seed + current[i])[0]
    steps = 0
    while live:
        steps += len(live)
        a = act(obs[live])
        if not discrete:
            a = np.clip(a, action_space.low, action_space.high)
        still = []
        for k, i in enumerate(live):
            o, r, term, trunc, _ = envs[i].step(a[k])
            out[current[i]] += r
            if term or trunc:
                if not queue[i]:
                    continue
                current[i] = queue[i].pop(0)
                o = envs[i].reset(seed=seed + current[i])[0]
            obs[i] = o
            still.append(i)
        live = still
    return out, steps


def to_buffer(learner, rollout: Rollout, inputs) -> None:
    """Fill the learner's SB3 rollout buffer from a rollout, as SB3's own collection would.

    Time-limit truncations are bootstrapped like SB3 does (r += gamma * V(final state)); values and
    log-probabilities are computed in one batch for the whole rollout.
    """
    model = learner.model
    buf = model.rollout_buffer
    T, E = rollout.rewards.shape
    obs = inputs(rollout.full_obs).astype(np.float32)
    flat_obs = obs.reshape(T * E, -1)
    flat_t = rollout.t.reshape(-1)
    values = learner.values(flat_obs, flat_t).reshape(T, E)
    rewards = rollout.rewards.copy()
    if rollout.truncations:
        steps, envs, finals, t_final = zip(*rollout.truncations)
        final_in = inputs.rows(np.stack(finals), np.asarray(envs)).astype(np.float32)
        rewards[list(steps), list(envs)] += model.gamma * learner.values(final_in, np.asarray(t_final))
    actions = rollout.actions.reshape(T, E, -1)
    with th.inference_mode():
        act_t = th.as_tensor(actions.reshape(T * E, -1), dtype=th.float32)
        if learner.discrete:
            act_t = act_t.long().flatten()
        _, log_prob, _ = model.policy.evaluate_actions(th.as_tensor(flat_obs), act_t)
    buf.reset()
    buf.observations[:] = obs.reshape(buf.observations.shape)
    buf.actions[:] = actions.reshape(buf.actions.shape)
    buf.rewards[:] = rewards
    buf.episode_starts[:] = rollout.episode_starts
    buf.values[:] = values
    buf.log_probs[:] = log_prob.numpy().reshape(T, E)
    buf.pos, buf.full = T, True
    last_in = inputs(rollout.last_full_obs).astype(np.float32)
    last_values = th.as_tensor(learner.values(last_in, rollout.last_t))
    buf.compute_returns_and_advantage(last_values, rollout.last_done)
    learner.after_rollout(flat_obs, flat_t, rollout.rewards, rollout.episode_starts, rollout.last_done)
    model.num_timesteps += T * E
