"""SB3 learners: an on-policy algorithm plus an auxiliary target (see ``aux.py``).

``build`` turns a :class:`~copier_run.config.LearnerConfig` into an SB3 model over given spaces.
The model is given a placeholder VecEnv that only carries the spaces and the number of envs: the
runner collects experience itself (``rollout.py``) and hands SB3 a filled rollout buffer.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

from copier_run.control.learners import ACTIVATION_NAMES, ALGO_NAMES
from copier_run.control.learners.aux import AuxiliaryLoss, attach
from copier_run.control.learners.pg import VPG

ALGOS: dict[str, type[OnPolicyAlgorithm]] = {"pg": VPG, "ppo": PPO, "a2c": A2C}
ACTIVATIONS = {"tanh": th.nn.Tanh, "relu": th.nn.ReLU}
assert tuple(ALGOS) == ALGO_NAMES and tuple(ACTIVATIONS) == ACTIVATION_NAMES  # the checks name these


class SpacesEnv(gym.Env):
    """Carries an observation and an action space for SB3's constructor; never stepped."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space):
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        raise RuntimeError("SpacesEnv only describes spaces; copier-run collects rollouts itself")


@dataclass
class Learner:
    """One trained policy: the SB3 model and the auxiliary loss wired into its optimizer."""

    model: OnPolicyAlgorithm
    aux: AuxiliaryLoss
    algo: str

    @property
    def policy(self):
        return self.model.policy

    @property
    def discrete(self) -> bool:
        return isinstance(self.model.action_space, gym.spaces.Discrete)

    @property
    def batch(self) -> int:
        return self.model.n_steps * self.model.n_envs

    def values(self, obs: np.ndarray, t: np.ndarray) -> np.ndarray:
        """State values for advantage estimation: the linear baseline for pg, else the critic."""
        if hasattr(self.model, "rollout_values"):
            return self.model.rollout_values(obs, t)
        with th.inference_mode():
            v = self.model.policy.predict_values(th.as_tensor(obs, dtype=th.float32))
        return v.numpy().reshape(-1)

    def after_rollout(self, obs, t, rewards, episode_starts, last_done) -> None:
        """Learner-specific work once a rollout is in the buffer (pg refits its baseline)."""
        if hasattr(self.model, "after_rollout"):
            self.model.after_rollout(obs, t, rewards, episode_starts, last_done)


def build(cfg, obs_space: gym.Space, action_space: gym.Space, seed: int) -> Learner:
    """An SB3 model for ``cfg`` (a LearnerConfig) with the paper's policy class, aux loss attached."""
    policy_kwargs = dict(
        net_arch=dict(pi=list(cfg.net_arch), vf=list(cfg.net_arch)),
        activation_fn=ACTIVATIONS[cfg.activation],
        ortho_init=cfg.ortho_init,
    )
    if isinstance(action_space, gym.spaces.Box):
        policy_kwargs["log_std_init"] = cfg.log_std_init
    if cfg.algo == "pg":  # no value network is trained: keep its head minimal
        policy_kwargs["net_arch"] = dict(pi=list(cfg.net_arch), vf=[])
    env = DummyVecEnv([lambda: SpacesEnv(obs_space, action_space)] * cfg.n_envs)
    common = dict(
        learning_rate=cfg.learning_rate,
        n_steps=cfg.n_steps,
        gamma=cfg.gamma,
        ent_coef=cfg.ent_coef,
        max_grad_norm=cfg.max_grad_norm,
        policy_kwargs=policy_kwargs,
        seed=seed,
        device="cpu",
    )
    if cfg.algo == "pg":
        model = VPG("MlpPolicy", env, normalize_advantage=cfg.normalize_advantage, baseline_reg=cfg.baseline_reg, **common)
        minibatch = None  # one step per batch: use every target
    elif cfg.algo == "ppo":
        model = PPO(
            "MlpPolicy", env, gae_lambda=cfg.gae_lambda, vf_coef=cfg.vf_coef, batch_size=cfg.batch_size,
            n_epochs=cfg.n_epochs, clip_range=cfg.clip_range, normalize_advantage=cfg.normalize_advantage, **common,
        )
        minibatch = cfg.batch_size
    else:
        model = A2C(
            "MlpPolicy", env, gae_lambda=cfg.gae_lambda, vf_coef=cfg.vf_coef,
            normalize_advantage=cfg.normalize_advantage, **common,
        )
        minibatch = None
    # A logger that writes nothing: SB3's configure(folder=None) would make an empty SB3-<date> folder
    # in the system temp dir for every policy (logger=tensorboard sets its own, see tblog.py).
    model.set_logger(Logger(folder=None, output_formats=[]))
    aux = attach(model.policy, minibatch, seed)
    return Learner(model, aux, cfg.algo)


def param_count(policy) -> int:
    """Parameters of the acting part of a policy (what Theorem 2's |pi| describes)."""
    parts = [policy.mlp_extractor.policy_net, policy.action_net]
    n = sum(p.numel() for m in parts for p in m.parameters())
    if hasattr(policy, "log_std"):
        n += policy.log_std.numel()
    return n
