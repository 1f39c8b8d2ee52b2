"""Check a command line before Hydra acts on it: every job it would run composes and plans.

Hydra reports a bad override over a dozen lines, and a multirun only finds a bad value when the
job that has it runs (after creating its sweep folder and running the jobs before it). Here the
command line is expanded the way Hydra's basic sweeper expands it (the config's
``hydra.sweeper.params``, then the command line's overrides, as a cartesian product), each job is
composed and planned without writing anything, and the first problem becomes one line.
"""

from __future__ import annotations

import itertools
import re

from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import MissingConfigException
from omegaconf import OmegaConf

from copier_run.config import bool_keys
from copier_run.errors import ConfigError

#: Hydra flags after which no job runs (the help texts)
NO_JOB = ("help", "hydra_help", "info", "shell_completion")


def _first_line(text: str) -> str:
    lines = str(text).strip().splitlines()
    return lines[0] if lines else ""


def composition_error(exc: Exception, overrides: list[str] = ()) -> str:
    """Hydra's and OmegaConf's composition errors as one line that starts with the override."""
    if isinstance(exc, MissingConfigException):
        group, _, option = (exc.missing_cfg_file or "").partition("/")
        choices = ", ".join(o for o in (exc.options or []) if not o.endswith("_schema"))
        if group and option:
            return f"{group}={option}: no such option in configs/{group}/ (choose one of {choices})"
    first = _first_line(exc)
    cause = exc.__cause__ or exc.__context__
    why = _first_line(cause) if cause else ""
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


def check_job(configs: str, overrides: list[str]) -> str | None:
    """Compose one job and plan it; its first problem as one line, or None."""
    from copier_run.plan import make_plan  # torch and SB3 load only once a job is checked

    try:
        with initialize_config_dir(configs, version_base="1.3"):
            cfg = compose("config", overrides=overrides)
        OmegaConf.to_container(cfg, resolve=True)
    except Exception as exc:
        return composition_error(exc, overrides)
    try:
        make_plan(cfg, overrides)
    except ConfigError as exc:
        return str(exc)
    return None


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
    for job in jobs:
        problem = check_job(configs, job)
        if problem:
            return problem if len(jobs) == 1 else f"{problem} (in the sweep job {' '.join(job)})"
    return None
