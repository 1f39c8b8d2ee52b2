"""Check a command line before Hydra acts on it: every job it would run composes and plans.

Hydra reports a bad override over a dozen lines, and a multirun only finds a bad value when the
job that has it runs (after creating its sweep folder and running the jobs before it). Here the
command line is expanded the way Hydra's basic sweeper expands it (the config's
``hydra.sweeper.params``, then the command line's overrides, as a cartesian product), each job is
composed and planned without writing anything, and the first problem becomes one line.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import re
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import MissingConfigException, OverrideParseException
from omegaconf import DictConfig, OmegaConf

from copier_run.config import bool_keys
from copier_run.errors import ConfigError, RunError

#: Hydra flags after which no job runs (the help texts)
NO_JOB = ("help", "hydra_help", "info", "shell_completion")


def _first_line(text: str) -> str:
    lines = str(text).strip().splitlines()
    return lines[0] if lines else ""


def composition_error(exc: Exception, overrides: list[str] = ()) -> str:
    """Hydra's and OmegaConf's composition errors as one line that starts with the override."""
    if isinstance(exc, OverrideParseException) and not exc.override.isascii():
        # Hydra's lexer takes non-ASCII characters only inside quotes (results_dir=résultats fails)
        key, _, value = exc.override.partition("=")
        bad = next(c for c in exc.override if not c.isascii())
        example = f"{key}='...'" if "," in value else f"{key}='{value}'"
        return (f"{exc.override}: a value with a non-ASCII character ({bad!r}) must be quoted for Hydra, "
                f"e.g. \"{example}\" (the double quotes are for the shell)")
    if isinstance(exc, MissingConfigException):
        group, _, option = (exc.missing_cfg_file or "").partition("/")
        choices = ", ".join(o for o in (exc.options or []) if not o.endswith("_schema"))
        if group and option:
            return f"{group}={option}: no such option in configs/{group}/ (choose one of {choices})"
    first = _first_line(exc)
    cause = exc.__cause__ or exc.__context__
    why = _first_line(cause) if cause else ""
    resolving = re.match(r"ValueError raised while resolving interpolation: (.+)", first)
    if resolving:  # a resolver of ours (config.mvc_node_budget) already says "key=value: why"
        return resolving.group(1)
    deleting = re.match(r"Error merging override (~\S+)", first)
    if deleting and "does not support deletion" in why:  # ~env.lam: a key of a nested schema
        return f"{deleting.group(1)}: {REQUIRED}"  # (the root's keys: deleted_required)
    merging = re.match(r"Error merging override (\S+)", first)
    if merging:  # "Error merging override seed=abc" + OmegaConf's reason
        return f"{merging.group(1)}: {why or first}"
    missing = re.match(r"Could not override '([^']+)'", first)
    if missing:  # a key the schema does not have, given without +
        key = missing.group(1)
        given = next((o for o in overrides if o.split("=", 1)[0].lstrip("+~") == key), key)
        return f"{given}: no such key in the config (with or without +)"
    if "NoneType" in first:  # a key below a group that is not selected (learner_a.gamma, graph_learner.x)
        for o in overrides:
            key = o.split("=", 1)[0].lstrip("+~")
            top = key.split(".")[0]
            if "." in key and top in OPTIONAL_GROUPS:
                return f"{o}: {OPTIONAL_GROUPS[top]}"
    return f"{first.rstrip('.')}: {why}" if why and why != first else first


#: groups that are unset unless chosen, and what to say about a key below them
OPTIONAL_GROUPS = {
    "learner_a": "learner_a is not set: choose one first (learner_a=pg, ppo or a2c)",
    "learner_b": "learner_b is not set: choose one first (learner_b=pg, ppo or a2c)",
    "graph_learner": "does not apply here (graph_learner belongs to env=mvc)",
    "ilp_learner": "does not apply here (ilp_learner belongs to env=mvc)",
    "milp_learner": "does not apply here (milp_learner belongs to env=path_planning)",
    "qcqp_learner": "does not apply here (qcqp_learner belongs to env=path_planning)",
}


#: why ``~seed`` is refused: every key of the schema is read by the code (a group may be removed)
REQUIRED = "a required key cannot be deleted (set it instead)"


def deleted_required(cfg: DictConfig, overrides: list[str]) -> str | None:
    """``~seed`` deletes a key of the schema from the composed config (OmegaConf allows it on the
    root), which every run reads: refused. ``~learner_a`` (a group) and ``~env.kwargs.g`` (a free-form
    entry) leave no schema key missing and pass."""
    for o in overrides:
        if not o.startswith("~"):
            continue
        key = o[1:].split("=", 1)[0]
        parent_key, _, leaf = key.rpartition(".")
        parent = OmegaConf.select(cfg, parent_key) if parent_key else cfg
        schema = OmegaConf.get_type(parent) if isinstance(parent, DictConfig) else None
        if not (schema and dataclasses.is_dataclass(schema)) or leaf not in {f.name for f in dataclasses.fields(schema)}:
            continue
        if leaf not in parent or OmegaConf.is_missing(parent, leaf):
            return f"{o}: {REQUIRED}"
    return None


def free_kwargs(args: list[str]) -> list[str]:
    """``env.kwargs.<k>=v`` as ``++env.kwargs.<k>=v``: env.kwargs is a free-form dict of
    ``gymnasium.make`` keywords, where Hydra would want ``+`` for a new key and refuse ``+`` for a
    key an env file already sets. Both spellings compose (and are recorded) the same."""
    return [f"++{a}" if re.match(r"env\.kwargs\.[^=]+=", a) else a for a in args]


def as_typed(overrides) -> str:
    """Overrides as the user typed them (``env.kwargs.g=1``, not the ``++`` form Hydra was given)."""
    return " ".join(o[2:] if o.startswith("++env.kwargs.") else o for o in overrides)


def run_stem(plan) -> Path:
    """Where a planned run writes: ``<results_dir>/.../seed_<n>`` (control plans: its CSV's stem)."""
    stem = getattr(plan, "stem", None) or plan.paths.csv.with_suffix("")
    return Path(os.path.abspath(stem))


def run_identity(plan) -> str:
    """What the runner compares on a rerun to tell one run from another in the same folder: the
    resolved config without the keys that only change how a run is reported or stored (and, for
    the baselines, the keys only the learned methods read)."""
    resolved = OmegaConf.to_container(plan.cfg, resolve=True, enum_to_str=True)
    if hasattr(plan, "paths"):  # a control plan
        from copier_run.control.runner import comparable

        resolved = comparable(resolved)
    else:
        from copier_run.combinatorial.experiment import comparable

        resolved = comparable(plan, resolved)
    return json.dumps(resolved, sort_keys=True, default=str)


def collision(a: list[str], b: list[str], stem: Path) -> str:
    """The line for two jobs of one sweep that would write different runs in one folder."""
    a_only, b_only = [o for o in a if o not in b], [o for o in b if o not in a]
    if not a_only:  # overrides that differ only through an interpolation
        return f"two jobs of the sweep ({as_typed(a)}) would both write {stem} with different configs"
    key = a_only[0].split("=", 1)[0].lstrip("+~")
    return (f"the sweep jobs {as_typed(a_only)} and {as_typed(b_only)} would both write {stem}: {key} is not part "
            f"of a run's folder name, so give each job its own results_dir (e.g. 'results_dir=<dir>/{key}${{{key}}}')")


def check_bools(overrides) -> str | None:
    """Booleans take true or false only: OmegaConf would read ``overwrite=1`` as true."""
    keys = bool_keys()
    for o in overrides:
        key = o.key_or_group
        if key not in keys:
            continue
        values = list(o.sweep_iterator()) if o.is_discrete_sweep() else [o.value()]
        for v in values:
            if not isinstance(v, bool):
                return f"{key}={v}: must be true or false"
    return None


def sweep_jobs(overrides) -> list[list[str]] | None:
    """The override lists of every job of a sweep, as Hydra's basic sweeper forms them
    (None if some sweep cannot be expanded here, e.g. a glob over config options)."""
    lists = []
    for o in overrides:
        key = o.get_key_element()
        try:
            if o.is_sweep_override():
                lists.append([f"{key}={v}" for v in o.sweep_string_iterator()])
            else:
                lists.append([f"{key}={o.get_value_element_as_str()}"])
        except Exception:
            return None
    return [list(job) for job in itertools.product(*lists)]


def plan_job(configs: str, overrides: list[str]):
    """Compose one job and plan it: (its first problem as one line, None) or (None, the plan)."""
    from copier_run.families import make_plan  # torch and SB3 load only once a job is checked

    try:
        with initialize_config_dir(configs, version_base="1.3"):
            cfg = compose("config", overrides=overrides)
        problem = deleted_required(cfg, overrides)
        if problem:
            return problem, None
        OmegaConf.to_container(cfg, resolve=True)
    except Exception as exc:
        return composition_error(exc, overrides), None
    try:
        return None, make_plan(cfg, overrides)
    except ConfigError as exc:
        return str(exc), None


def check_job(configs: str, overrides: list[str]) -> str | None:
    """Compose one job and plan it; its first problem as one line, or None."""
    return plan_job(configs, overrides)[0]


def effective_config(configs: str, args: list[str]) -> str | None:
    """What ``--cfg job`` (or ``all``) prints: the config as the run records it in its .yaml
    (resolved, env.learner applied over the learner groups), not Hydra's composition before
    make_plan; None for other modes. Call after check_command_line found no problem."""
    from hydra._internal.utils import get_args_parser

    parsed = get_args_parser().parse_args(args)
    if parsed.cfg not in ("job", "all"):
        return None
    problem, plan = plan_job(configs, parsed.overrides)
    if problem:  # check_command_line reports it first; kept for a direct caller
        raise RunError(problem)
    shown = OmegaConf.create(OmegaConf.to_container(plan.cfg, resolve=True, enum_to_str=True))
    if parsed.cfg == "all":  # Hydra's own node as Hydra shows it, then the job's
        with initialize_config_dir(configs, version_base="1.3"):
            hydra_node = compose("config", overrides=parsed.overrides, return_hydra_config=True).hydra
        shown = OmegaConf.merge({"hydra": OmegaConf.to_container(hydra_node, resolve=False)}, shown)
    package = None if parsed.package in (None, "_global_") else parsed.package
    if package is None:
        return OmegaConf.to_yaml(shown)
    node = OmegaConf.select(shown, package)
    if node is None:
        raise ConfigError("--package", package, "no such key in the config")
    return f"# @package {package}\n{OmegaConf.to_yaml(node)}" if isinstance(node, DictConfig) else f"{node}\n"


def check_command_line(configs: str, args: list[str]) -> str | None:
    """The first problem of the jobs ``copier-run args`` would run, as one line; None if none."""
    from hydra._internal.utils import get_args_parser  # Hydra's own argument parser

    parsed = get_args_parser().parse_args(args)  # a bad flag: argparse's usage line, exit 2
    modes = [f for f, on in (("--run", parsed.run), ("--multirun", parsed.multirun), ("--cfg", parsed.cfg),
                             ("--info", parsed.info), ("--shell-completion", parsed.shell_completion)) if on]
    if len(modes) > 1:  # Hydra raises a ValueError with a traceback for this
        return f"{' and '.join(modes)}: give only one of --run, --multirun, --cfg, --info, --shell-completion"
    if any(getattr(parsed, f, None) for f in NO_JOB):
        return None
    parser = OverridesParser.create()
    try:
        given = parser.parse_overrides(parsed.overrides)
    except Exception as exc:
        return composition_error(exc)
    problem = check_bools(given)
    if problem:
        return problem
    plain = [o.input_line for o in given if not o.is_sweep_override()]
    try:  # the config (without sweeps) tells whether this is a multirun, and its sweep params
        with initialize_config_dir(configs, version_base="1.3"):
            hydra_cfg = compose("config", overrides=plain, return_hydra_config=True).hydra
    except Exception as exc:
        return composition_error(exc, plain)
    multirun = parsed.multirun or hydra_cfg.mode is not None and str(hydra_cfg.mode) in ("MULTIRUN", "RunMode.MULTIRUN")
    if not multirun:
        return check_job(configs, parsed.overrides)
    params = [f"{k}={v}" for k, v in (hydra_cfg.sweeper.get("params") or {}).items()]
    try:
        jobs = sweep_jobs(parser.parse_overrides(params) + given)
    except Exception as exc:
        return composition_error(exc)
    if jobs is None:
        return None  # Hydra checks what cannot be expanded here
    problem = check_bools(parser.parse_overrides(params))
    if problem:
        return problem
    planned: dict[Path, tuple[list[str], str]] = {}  # run folder -> the first job that writes it, its run
    for job in jobs:
        problem, plan = plan_job(configs, job)
        if problem:
            return problem if len(jobs) == 1 else f"{problem} (in the sweep job {as_typed(job)})"
        stem, identity = run_stem(plan), run_identity(plan)
        first = planned.setdefault(stem, (job, identity))
        # Another run in that folder would be lost (skipped as "in use", or refused as "a different
        # config"). The same run twice is not (Makefile: method=single 'lam=${env.lam}' over the
        # preset's lam values): one job runs it, the others find it complete or in use and skip.
        if first[1] != identity:
            return collision(first[0], job, stem)
    return None
