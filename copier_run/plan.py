"""From a composed config to a checked plan: views, learners per policy, budgets, result paths.

Everything that can be wrong with a config is found here, before anything is built or written;
each problem is a :class:`ConfigError` naming the key and the value.
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
from omegaconf import DictConfig, OmegaConf, open_dict

from copier_run import learners
from copier_run.envs import check_env_id
from copier_run.errors import ConfigError
from copier_run.records import RunPaths
from copier_run.config import ENV_SCHEMAS, FAMILY_KEYS, Family, family_of, unknown_keys
from copier_run.views import SPLITS, View, make_views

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


#: the sane range of every integer key: beyond it a value is a typo, or overflows on the way
INT_RANGES = {
    "seed": (0, 2**31 - 1),
    "total_timesteps": (1, 10**12),
    "eval_episodes": (1, 100_000),
    "eval_every": (1, 10**6),
    "checkpoint_every": (1, 10**6),
    "torch_threads": (1, 1024),
}


def check_range(key: str, value, lo, hi) -> None:
    if not lo <= value <= hi:
        raise ConfigError(key, value, f"must lie in [{lo}, {hi}]")


def check_finite(key: str, value, lo: float | None = None, hi: float | None = None, open_lo: bool = False) -> None:
    """A finite float, optionally in [lo, hi] (or (lo, hi] with ``open_lo``)."""
    if not math.isfinite(value):
        raise ConfigError(key, value, "must be a finite number")
    if lo is not None and (value < lo or (open_lo and value == lo)):
        raise ConfigError(key, value, f"must be {'>' if open_lo else '>='} {lo}")
    if hi is not None and value > hi:
        raise ConfigError(key, value, f"must be <= {hi}")


def check_results_dir(results_dir: str) -> None:
    """The results folder must be a folder we can create and write, found before anything is written."""
    if not str(results_dir).strip():
        raise ConfigError("results_dir", repr(results_dir), "is empty: name a folder, e.g. results_dir=results/runs")
    path = Path(results_dir).absolute()
    for parent in (path, *path.parents):
        if parent.exists():
            if not parent.is_dir():
                raise ConfigError("results_dir", results_dir, f"{parent} exists and is not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ConfigError("results_dir", results_dir, f"{parent} is not writable")
            break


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


def check_family_keys(cfg: DictConfig, overrides) -> None:
    """A key or group of another experiment family, given on the command line, is refused."""
    fam = family_of(cfg)
    env_choice = next((o.split("=", 1)[1] for o in overrides if o.split("=", 1)[0] == "env"), None)
    here = f"env={env_choice}" if env_choice else f"the {fam} family"
    for o in overrides:
        key = o.split("=", 1)[0].lstrip("+~")
        if fam != Family.control.value and key in ("exchange", "exchange.mode"):
            # the combinatorial code never reads the exchange mode (the default config has one; only a
            # choice on the command line is refused): say what does what it asks
            raise ConfigError(key, o.split("=", 1)[1] if "=" in o else None,
                              f"does not apply to {here}: method=copier always exchanges solutions; "
                              "method=single trains the views without exchange, and exchange.to=worse|both "
                              "chooses who is taught")
        mine = FAMILY_KEYS[fam]
        for other, keys in FAMILY_KEYS.items():
            if other == fam or any(key == k or key.startswith(k + ".") for k in mine):
                continue  # exchange.to belongs to both combinatorial families
            if any(key == k or key.startswith(k + ".") for k in keys):
                raise ConfigError(key, o.split("=", 1)[1] if "=" in o else None,
                                  f"does not apply to {here} (it belongs to the {other} family)")
    for other in (Family.mvc.value, Family.path_planning.value):  # groups an env file selects stay unset elsewhere
        for key in FAMILY_KEYS[other]:
            if fam != other and "." not in key and cfg.get(key) is not None:
                raise ConfigError(key, None, f"does not apply to {here} (it belongs to the {other} family)")


#: combinatorial families registered from outside the package: env.family -> planner(cfg) -> CombPlan
FAMILIES: dict = {}


def register_family(name: str, schema: type, planner, keys: tuple[str, ...] = ("exchange.to",)) -> None:
    """Make a combinatorial family known to ``copier-run`` from the user's own module.

    Why this hook exists: without it, a family needs edits inside the package (config.py: its schema,
    ``Family``, ``ENV_SCHEMAS``, ``FAMILY_KEYS``, ``register()``; this module's dispatch below), which
    users running co-training on their own problems should not have to make (docs/extending.md,
    "A new combinatorial family"). It adds the
    same entries that mvc and path_planning have: ``schema`` (a dataclass whose ``family`` field
    defaults to ``name``) as ``schema/env/<name>``, so that an env file types itself with
    ``/schema/env@_here_: <name>``; ``keys``, the top-level keys only this family accepts; and
    ``planner(cfg)``, which checks the composed config and returns its
    :class:`~copier_run.combinatorial.experiment.CombPlan`. Call it in the process that composes the
    config, before ``copier_run.cli.entry()`` runs.
    """
    from hydra.core.config_store import ConfigStore

    if name in ENV_SCHEMAS and FAMILIES.get(name) is not planner:
        raise ValueError(f"env family {name!r} is already defined")
    ENV_SCHEMAS[name] = schema
    FAMILY_KEYS[name] = tuple(keys)
    ConfigStore.instance().store(group="schema/env", name=name, node=schema)
    FAMILIES[name] = planner


def make_plan(cfg: DictConfig, overrides: list[str] = ()) -> Plan:
    """Check ``cfg`` and plan its run; ``overrides`` are the command line's (for precedence)."""
    method = cfg.method.value
    unknown = unknown_keys(cfg)
    if unknown:
        raise ConfigError(unknown[0], OmegaConf.select(cfg, unknown[0]), "no such key in the config (with or without +)")
    check_family_keys(cfg, overrides)
    for key in ("seed", "torch_threads"):
        check_range(key, cfg[key], *INT_RANGES[key])
    if family_of(cfg) in FAMILIES:  # a family registered with register_family
        check_results_dir(cfg.results_dir)
        return FAMILIES[family_of(cfg)](cfg)
    if family_of(cfg) == Family.mvc.value:
        check_results_dir(cfg.results_dir)
        from copier_run.combinatorial.mvc_run import make_mvc_plan

        return make_mvc_plan(cfg)
    if family_of(cfg) == Family.path_planning.value:
        check_results_dir(cfg.results_dir)
        from copier_run.combinatorial.path_run import make_path_plan

        return make_path_plan(cfg)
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
