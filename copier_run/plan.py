"""From a composed config to a checked plan: views, learners per policy, budgets, result paths.

Everything that can be wrong with a config is found here, before anything is built or written;
each problem is a :class:`ConfigError` naming the key and the value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
from omegaconf import DictConfig, OmegaConf, open_dict

from copier_run import learners
from copier_run.envs import check_env_id
from copier_run.errors import ConfigError
from copier_run.records import RunPaths
from copier_run.views import View, make_views

#: results folder names of the paper's environments; any other id is used as it is
ENV_NAMES = {"Acrobot-v1": "acrobot", "Swimmer-v5": "swimmer", "Hopper-v5": "hopper"}


@dataclass
class PolicySpec:
    """One policy to train: its name, the views it is trained and evaluated on, its learner."""

    name: str  # 'A', 'B', ... for per-view policies; 'union' or 'full' for the baselines
    train_views: list[View]  # one view, or every view for union; [] means the full state
    eval_views: list[str]  # row labels in the CSV
    learner: DictConfig
    budget: int  # env steps this policy trains on
    iterations: int


@dataclass
class Plan:
    cfg: DictConfig
    env_name: str
    views_name: str
    views: list[View]
    policies: list[PolicySpec]
    iterations: int
    paths: RunPaths
    observation_space: gym.spaces.Box
    action_space: gym.Space

    @property
    def exchange(self) -> str:
        """The exchange actually used: only CoPiEr exchanges; baselines train without it."""
        return self.cfg.exchange.mode.value if self.cfg.method.value == "copier" else "none"


def _learner_for(cfg: DictConfig, view_name: str) -> tuple[str, DictConfig]:
    key = f"learner_{view_name.lower()}"
    own = cfg.get(key)
    return (key, own) if own is not None else ("learner", cfg.learner)


def check_shared_actions(mode: str, spaces: dict[str, gym.Space]) -> None:
    """Interactive exchange compares action distributions, so every view must act in one space."""
    items = list(spaces.items())
    for name, space in items[1:]:
        if space != items[0][1]:
            raise ConfigError(
                "exchange.mode", mode,
                f"needs a shared action space, but view {items[0][0]} acts in {items[0][1]} and view {name} in {space}",
            )


def make_plan(cfg: DictConfig) -> Plan:
    method = cfg.method.value
    if cfg.total_timesteps <= 0:
        raise ConfigError("total_timesteps", cfg.total_timesteps, "must be positive")
    if cfg.seed < 0:
        raise ConfigError("seed", cfg.seed, "must be a non-negative integer")
    for key in ("lam", "lam_final"):
        v = cfg[key]
        if not math.isfinite(v) or v < 0:
            raise ConfigError(key, v, "must be a finite number >= 0")
    for key in ("eval_episodes", "eval_every", "checkpoint_every", "torch_threads"):
        if cfg[key] < 1:
            raise ConfigError(key, cfg[key], "must be at least 1")
    if not 0 < cfg.diagnostics.sigma < 1:
        raise ConfigError("diagnostics.sigma", cfg.diagnostics.sigma, "must lie in (0, 1)")

    if OmegaConf.is_missing(cfg.env, "id"):
        raise ConfigError("env.id", "???", "is required: name a gymnasium id, e.g. env=gym env.id=Pendulum-v1")
    env = check_env_id(cfg.env.id, OmegaConf.to_container(cfg.env.kwargs))
    obs_space, action_space = env.observation_space, env.action_space
    env.close()
    n = obs_space.shape[0]
    split = cfg.env.default_views if cfg.views.split == "default" else cfg.views.split
    custom = {k: (list(cfg.views[k]) if cfg.views[k] is not None else None) for k in ("a", "b", "c", "d")}
    views_name, views = make_views(split, custom, n)

    env_learner = {k: v for k, v in OmegaConf.to_container(cfg.env.learner).items() if v is not None}
    for key in ("learner", "learner_a", "learner_b"):
        if cfg.get(key) is not None:
            with open_dict(cfg):  # the env's own learner settings win over the learner group's
                cfg[key] = OmegaConf.merge(cfg[key], env_learner)
            learners.check(cfg[key], key)

    k = len(views)
    if method in ("copier", "single"):
        per = cfg.total_timesteps // k if method == "copier" else cfg.total_timesteps
        specs = []
        for v in views:
            key, lcfg = _learner_for(cfg, v.name)
            specs.append((v.name, [v], [v.name], lcfg, per, key))
    elif method == "union":
        specs = [("union", views, [v.name for v in views], cfg.learner, cfg.total_timesteps, "learner")]
    else:
        specs = [("full", [], ["full"], cfg.learner, cfg.total_timesteps, "learner")]

    policies, keys = [], []
    for name, train_views, evals, lcfg, budget, key in specs:
        batch = lcfg.n_steps * lcfg.n_envs
        iters = budget // batch
        if iters < 1:
            raise ConfigError(
                "total_timesteps", cfg.total_timesteps,
                f"gives policy {name} {budget} steps, less than one batch ({key}.n_steps x {key}.n_envs = {batch})",
            )
        policies.append(PolicySpec(name, train_views, evals, lcfg, budget, iters))
        keys.append(key)
    first = policies[0].learner
    for p, key in zip(policies[1:], keys[1:]):
        if p.learner.n_steps * p.learner.n_envs != first.n_steps * first.n_envs:
            bad, good = (key, keys[0]) if key != "learner" else (keys[0], key)
            lb = cfg[bad]
            raise ConfigError(
                f"{bad}.n_steps", lb.n_steps,
                f"views train in lockstep: {bad} has a batch of {lb.n_steps} x {lb.n_envs} = {lb.n_steps * lb.n_envs} "
                f"steps but {good} has {cfg[good].n_steps} x {cfg[good].n_envs} = {cfg[good].n_steps * cfg[good].n_envs}",
            )
    if method == "copier" and cfg.exchange.mode.value == "interactive":
        check_shared_actions("interactive", {v.name: action_space for v in views})

    env_name = ENV_NAMES.get(cfg.env.id, cfg.env.id)
    paths = RunPaths.at(cfg.results_dir, env_name, views_name, method, cfg.seed)
    return Plan(cfg, env_name, views_name, views, policies, policies[0].iterations, paths, obs_space, action_space)
