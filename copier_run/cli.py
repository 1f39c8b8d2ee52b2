"""``copier-run``: compose the Hydra config, check it, run it. Nothing else happens here."""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from copier_run.config import register
from copier_run.errors import RunError
from copier_run.interrupt import Interrupted

register()
#: the configs/ folder at the repository root (installed editable by `make install`)
CONFIGS = str(Path(__file__).resolve().parent.parent / "configs")


@hydra.main(version_base="1.3", config_path=CONFIGS, config_name="config")
def main(cfg: DictConfig) -> str:
    # Imported here so that `copier-run --help` and config errors do not pay for torch and SB3.
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from copier_run.plan import make_plan
    from copier_run.runner import run

    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    try:
        plan = make_plan(cfg, list(hc.overrides.task))
        if getattr(plan, "family", "control") != "control":
            from copier_run.combinatorial.experiment import run as run_combinatorial

            return run_combinatorial(plan, multirun=multirun)
        return run(plan, multirun=multirun)
    except RunError as exc:
        if multirun:  # one job's problem: say it, and let the sweep's other jobs run
            print(f"copier-run: error: {exc}", file=sys.stderr, flush=True)
            return "error"
        fail(str(exc), exc.exit_code)
    except Interrupted as exc:
        if exc.where:  # a combinatorial run says where it stopped and what it resumes from itself
            where, then = exc.where, exc.then
        else:
            where = f"at iteration {exc.iteration}"
            then = f"resume from the checkpoint at iteration {exc.resume_from}" if exc.resume_from else "start it again (no checkpoint yet)"
        print(f"copier-run: interrupted ({exc.name}) {where}; rerun the same command to {then}", file=sys.stderr, flush=True)
        sys.exit(exc.exit_code)


def fail(message: str, code: int = 2) -> None:
    print(f"copier-run: error: {message}", file=sys.stderr)
    sys.exit(code)


def entry() -> None:
    """Console script: every job the command line asks for is checked first (one line, exit 2)."""
    from copier_run.precheck import check_command_line

    problem = check_command_line(CONFIGS, sys.argv[1:])
    if problem:
        fail(problem)
    main()


if __name__ == "__main__":
    entry()
