"""From a composed control config to a checked plan: views, learners per policy, budgets, result paths.

Everything that can be wrong with a config is found here, before anything is built or written;
each problem is a :class:`ConfigError` naming the key and the value.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass

import gymnasium as gym
from omegaconf import DictConfig, OmegaConf, open_dict

from copier_run.control import learners
from copier_run.control.envs import check_env_id
from copier_run.checks import check_finite, check_range, check_results_dir
from copier_run.errors import ConfigError
from copier_run.records import RunPaths
from copier_run.control.views import SPLITS, View, make_views

CONTROL_METHODS = ("copier", "single", "union", "full")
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


#: the sane range of the control family's own integer keys (families.make_plan checks the shared ones,
#: checks.SHARED_INT_RANGES): beyond it a value is a typo, or overflows on the way
INT_RANGES = {
    "total_timesteps": (1, 10**12),
    "eval_episodes": (1, 100_000),
    "eval_every": (1, 10**6),
    "checkpoint_every": (1, 10**6),
}


def explicit_learner_keys(overrides: list[str]) -> set[str]:
    """``learner.gamma``-style keys set on the command line (they win over ``env.learner``)."""
    out = set()
    for o in overrides:
        key = o.split("=", 1)[0].lstrip("+~")
        group, _, name = key.partition(".")
        if group in ("learner", "learner_a", "learner_b") and name:
            out.add(f"{group}.{name.split('.')[0]}")
    return out


@functools.lru_cache(maxsize=64)
def env_spaces(env_id: str, kwargs_json: str) -> tuple[gym.spaces.Box, gym.Space]:
    """The spaces of one env built, reset and stepped from ``env.id`` and ``env.kwargs`` (once per
    process: checking the 60 jobs of a sweep builds each env once)."""
    env = check_env_id(env_id, json.loads(kwargs_json))
    spaces = env.observation_space, env.action_space
    env.close()
    return spaces


def make_control_plan(cfg: DictConfig, overrides: list[str] = ()) -> Plan:
    """Check a control config (the keys every family shares are checked already:
    :func:`copier_run.families.make_plan`) and plan its run."""
    method = cfg.method.value
    if method not in CONTROL_METHODS:
        raise ConfigError("method", method, f"does not apply to a control env; choose one of {', '.join(CONTROL_METHODS)}")
    for key, (lo, hi) in INT_RANGES.items():
        check_range(key, cfg[key], lo, hi)
    for key in ("lam", "lam_final", "env.lam"):
        check_finite(key, OmegaConf.select(cfg, key), lo=0.0)
    if not 0 < cfg.diagnostics.sigma < 1:
        raise ConfigError("diagnostics.sigma", cfg.diagnostics.sigma, "must lie in (0, 1)")
    if cfg.diagnostics.policy_bits is not None:
        check_finite("diagnostics.policy_bits", cfg.diagnostics.policy_bits, lo=0.0, open_lo=True)
    check_results_dir(cfg.results_dir)

    if OmegaConf.is_missing(cfg.env, "id"):
        raise ConfigError("env.id", "???", "is required: name a gymnasium id, e.g. env=gym env.id=Pendulum-v1")
    # gymnasium refuses 0 itself (TimeLimit), but takes -1 as "no time limit": an env that never ends
    # an episode by itself (Pendulum) would then hang the first evaluation.
    steps = cfg.env.kwargs.get("max_episode_steps")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        raise ConfigError("env.kwargs.max_episode_steps", steps, "must be a positive integer (the steps after which an episode is cut)")
    obs_space, action_space = env_spaces(cfg.env.id, json.dumps(OmegaConf.to_container(cfg.env.kwargs), sort_keys=True))
    n = obs_space.shape[0]
    split = cfg.env.default_views if cfg.views.split == "default" else cfg.views.split
    if cfg.views.split == "default" and split not in SPLITS:
        raise ConfigError("env.default_views", split, f"unknown split; choose one of {', '.join(SPLITS)}")
    custom = {k: (list(cfg.views[k]) if cfg.views[k] is not None else None) for k in ("a", "b", "c", "d")}
    views_name, views = make_views(split, custom, n)

    # Precedence: learner group < env.learner (the env's needs) < a learner key on the command line.
    env_learner = {k: v for k, v in OmegaConf.to_container(cfg.env.learner).items() if v is not None}
    for k, v in env_learner.items():
        learners.check_value(f"env.learner.{k}", k, v)
    explicit = explicit_learner_keys(list(overrides))
    for key in ("learner", "learner_a", "learner_b"):
        if cfg.get(key) is not None:
            wins = {k: v for k, v in env_learner.items() if f"{key}.{k}" not in explicit}
            with open_dict(cfg):
                cfg[key] = OmegaConf.merge(cfg[key], wins)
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

    env_name = ENV_NAMES.get(cfg.env.id, cfg.env.id)
    paths = RunPaths.at(cfg.results_dir, env_name, views_name, method, cfg.seed)
    return Plan(cfg, env_name, views_name, views, policies, policies[0].iterations, paths, obs_space, action_space)
