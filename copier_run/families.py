"""The experiment families and the two calls every run goes through: :func:`make_plan` (the checks
all families share, then the family's own planner) and :func:`run` (the family's runner).

A family is the control family (``copier_run.control``), one of the two combinatorial families
(``copier_run.combinatorial``: mvc, path_planning), or one registered from the user's own module
with :func:`register_family`.
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from copier_run.checks import SHARED_INT_RANGES, check_range, check_results_dir
from copier_run.config import ENV_SCHEMAS, FAMILY_KEYS, Family, family_of, unknown_keys
from copier_run.errors import ConfigError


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
    ``Family``, ``ENV_SCHEMAS``, ``FAMILY_KEYS``, ``register()``; this module's dispatch, :func:`make_plan`), which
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


def make_plan(cfg: DictConfig, overrides: list[str] = ()):
    """Check ``cfg`` and plan its run; ``overrides`` are the command line's (for precedence). A control
    plan is a :class:`copier_run.control.plan.Plan`, a combinatorial one a
    :class:`copier_run.combinatorial.experiment.CombPlan`."""
    unknown = unknown_keys(cfg)
    if unknown:
        raise ConfigError(unknown[0], OmegaConf.select(cfg, unknown[0]), "no such key in the config (with or without +)")
    check_family_keys(cfg, overrides)
    for key, (lo, hi) in SHARED_INT_RANGES.items():
        check_range(key, cfg[key], lo, hi)
    family = family_of(cfg)
    if family in FAMILIES:  # a family registered with register_family
        check_results_dir(cfg.results_dir)
        return FAMILIES[family](cfg)
    # imported here: a family's modules (torch, SB3, SCIP) load only when a run of it is planned
    if family == Family.mvc.value:
        check_results_dir(cfg.results_dir)
        from copier_run.combinatorial.mvc_run import make_mvc_plan

        return make_mvc_plan(cfg)
    if family == Family.path_planning.value:
        check_results_dir(cfg.results_dir)
        from copier_run.combinatorial.path_run import make_path_plan

        return make_path_plan(cfg)
    from copier_run.control.plan import make_control_plan

    return make_control_plan(cfg, overrides)


def runner(plan):
    """The function that runs ``plan`` (``runner(plan)(plan, multirun=...)``), its family's modules
    imported: the CLI imports them (torch, SB3, SCIP) before it counts the run as started, so that a
    signal during the imports is still "nothing was written"."""
    if getattr(plan, "family", "control") != "control":
        from copier_run.combinatorial.experiment import run as run_combinatorial

        return run_combinatorial
    from copier_run.control.runner import run as run_control

    return run_control


def run(plan, multirun: bool = False) -> str:
    """Train (or resume, or skip) a planned run with its family's runner; returns what happened."""
    return runner(plan)(plan, multirun=multirun)
