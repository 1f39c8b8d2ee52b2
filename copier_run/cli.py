"""``copier-run``: compose the Hydra config, check it, run it. Nothing else happens here."""

from __future__ import annotations

import signal
import sys
import threading

from copier_run.console import say


def _stop_while_importing(signum, frame) -> None:
    # Ctrl-C in copier-run's first half second, while Hydra and OmegaConf import: nothing is written yet
    say(f"copier-run: interrupted ({signal.Signals(signum).name}) before the run started; nothing was written", err=True)
    sys.exit(128 + signum)


_BEFORE_IMPORTS = {}  # the handlers this module's imports replace for a moment (restored below)
if threading.current_thread() is threading.main_thread():
    for _s in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(_s) is not signal.SIG_IGN:  # an ignored signal (nohup) stays ignored
            _BEFORE_IMPORTS[_s] = signal.signal(_s, _stop_while_importing)

import json  # noqa: E402 (the imports below are the ones the handler above covers)
import shutil  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import hydra  # noqa: E402
from hydra.core.utils import JobStatus  # noqa: E402
from hydra.experimental.callback import Callback  # noqa: E402
from hydra.types import RunMode  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

from copier_run.config import register  # noqa: E402
from copier_run.errors import RunError  # noqa: E402
from copier_run.interrupt import Interrupted  # noqa: E402

register()
for _s, _h in _BEFORE_IMPORTS.items():  # entry() installs its own; importers keep theirs
    signal.signal(_s, _h)
#: the configs/ folder at the repository root (installed editable by `make install`)
CONFIGS = str(Path(__file__).resolve().parent.parent / "configs")
#: set once a run (or a sweep) has begun in this process: a signal outside a run's own handlers no
#: longer means that nothing was written
STARTED = False
#: the sweep's jobs as SweepOutcome read them at its end: [{"code": exit code or 0, "overrides": [...],
#: "stopped": true when a signal stopped the job}]
SWEEP_JOBS: list[dict] = []
#: a sweep whose jobs run in other processes (joblib, submitit), while it runs in this process:
#: {"folder": its job_outcomes folder, "stopping": the signal that stopped it, or None}
SWEEP: dict = {}
#: in a sweep's job_outcomes folder: the name of the signal that stopped the sweep (no job starts after it)
STOP_FILE = "stopped"
BASIC_LAUNCHER = "hydra._internal.core_plugins.basic_launcher.BasicLauncher"


@dataclass
class JobFailed:
    """What a sweep job returns when it was refused or stopped by a signal (its line is already
    printed): Hydra would stop collecting the other jobs' results at a raised exception, and joblib
    would kill the jobs still running (SIGKILL: their metadata would stay ``running``)."""

    code: int
    stopped: bool = False


def outcomes_folder(hydra_cfg) -> Path:
    """A sweep's ``job_outcomes`` folder, relative to where copier-run started (a job's cwd may differ)."""
    return Path(str(hydra_cfg.runtime.cwd)) / str(hydra_cfg.sweep.dir) / "job_outcomes"


def jobs_elsewhere(hydra_cfg) -> bool:
    """Whether a sweep's jobs run in processes of their own (not Hydra's basic launcher, in this one)."""
    return str(hydra_cfg.launcher.get("_target_", BASIC_LAUNCHER)) != BASIC_LAUNCHER


def mark_stopped(folder: Path, signum: int) -> None:
    """Note in the sweep's folder that a signal stopped it: the jobs that have not started yet see
    it and do not start (the running ones got the signal too, or finish)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / STOP_FILE).write_text(signal.Signals(signum).name + "\n", encoding="utf-8")


def mark_started() -> None:
    global STARTED
    STARTED = True


@hydra.main(version_base="1.3", config_path=CONFIGS, config_name="config")
def main(cfg: DictConfig) -> str:
    # Imported here so that `copier-run --help` and config errors do not pay for torch and SB3.
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from copier_run.families import make_plan, runner

    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    elsewhere = multirun and jobs_elsewhere(hc)
    if elsewhere and (outcomes_folder(hc) / STOP_FILE).exists():
        name = (outcomes_folder(hc) / STOP_FILE).read_text(encoding="utf-8").strip()
        say(f"copier-run: not started: the sweep was stopped ({name}); rerun the same command to run it", err=True)
        return JobFailed(128 + signal.Signals[name].value, stopped=True)
    try:
        plan = make_plan(cfg, list(hc.overrides.task))
        run = runner(plan)
        mark_started()
        return run(plan, multirun=multirun)
    except RunError as exc:
        if multirun:  # one job's problem: say it, and let the sweep's other jobs run
            say(f"copier-run: error: {exc}", err=True)
            return JobFailed(exc.exit_code)  # counted by SweepOutcome: the sweep exits non-zero
        fail(str(exc), exc.exit_code)
    except Interrupted as exc:
        if exc.where:  # a combinatorial run says where it stopped and what it resumes from itself
            where, then = exc.where, exc.then
        else:
            where = f"at iteration {exc.iteration}"
            then = f"resume from the checkpoint at iteration {exc.resume_from}" if exc.resume_from else "start it again (no checkpoint yet)"
        say(f"copier-run: interrupted ({exc.name}) {where}; rerun the same command to {then}", err=True)
        if elsewhere:  # the sweep's other running jobs, which the signal reached too, record where they stopped
            mark_stopped(outcomes_folder(hc), exc.signum)
            return JobFailed(exc.exit_code, stopped=True)
        sys.exit(exc.exit_code)


def fail(message: str, code: int = 2) -> None:
    say(f"copier-run: error: {message}", err=True)
    sys.exit(code)


class SweepOutcome(Callback):
    """Hydra callback (configs/config.yaml, hydra.callbacks): a sweep in which a job failed exits
    non-zero. Jobs may run in other processes (joblib, submitit), so each job leaves its outcome in
    the sweep's folder (``<hydra.sweep.dir>/job_outcomes/<job num>.json``) and the sweep's own
    process reads them at the end; entry() prints the closing line and exits."""

    @staticmethod
    def folder(config: DictConfig) -> Path:
        return outcomes_folder(config.hydra)

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        mark_started()
        SWEEP_JOBS.clear()
        SWEEP.clear()
        shutil.rmtree(self.folder(config), ignore_errors=True)  # a sweep dir given twice: this sweep's only
        if jobs_elsewhere(config.hydra):  # a signal to this process stops the sweep, not its jobs (_stop)
            SWEEP.update(folder=self.folder(config), stopping=None)

    def on_job_end(self, config: DictConfig, job_return, **kwargs) -> None:
        if config.hydra.mode != RunMode.MULTIRUN:
            return
        ok = job_return.status == JobStatus.COMPLETED  # else an exception, which Hydra re-raises itself
        value = job_return.return_value if ok else None
        code = value.code if isinstance(value, JobFailed) else 0 if ok else 1
        folder = self.folder(config)
        folder.mkdir(parents=True, exist_ok=True)
        outcome = {"code": code, "overrides": list(config.hydra.overrides.task),
                   "stopped": isinstance(value, JobFailed) and value.stopped}
        (folder / f"{config.hydra.job.num}.json").write_text(json.dumps(outcome) + "\n", encoding="utf-8")

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        files = sorted(self.folder(config).glob("*.json"), key=lambda f: int(f.stem))
        SWEEP_JOBS[:] = [json.loads(f.read_text(encoding="utf-8")) for f in files]
        SWEEP.pop("folder", None)  # from here a signal stops this process again (_stop)


def sweep_failures() -> tuple[str, int] | None:
    """The closing line of a sweep in which jobs failed or a signal stopped it (after ``copier-run: ``),
    and its exit code (the failed jobs' own if they agree, else 1; 128 + the signal's number for a
    stop); None if none failed. Jobs skipped as complete or busy did not fail."""
    from copier_run.precheck import as_typed

    failed = [j for j in SWEEP_JOBS if j["code"] and not j.get("stopped")]
    stopped = [j for j in SWEEP_JOBS if j.get("stopped")]
    common = set.intersection(*(set(j["overrides"]) for j in SWEEP_JOBS)) if SWEEP_JOBS else set()

    def names(jobs: list[dict]) -> str:  # a job by what is its own
        return "; ".join(as_typed(o for o in j["overrides"] if o not in common) or as_typed(j["overrides"]) for j in jobs)

    if failed:
        codes = {j["code"] for j in failed}
        also = f"; {len(stopped)} stopped by a signal ({names(stopped)})" if stopped else ""
        line = f"error: {len(failed)} of {len(SWEEP_JOBS)} sweep jobs failed ({names(failed)}){also}; the others ran"
        return line, codes.pop() if len(codes) == 1 else 1
    if stopped:
        code = max(j["code"] for j in stopped)
        line = (f"interrupted ({signal.Signals(code - 128).name}): {len(stopped)} of {len(SWEEP_JOBS)} sweep jobs stopped "
                f"or not started ({names(stopped)}), each recorded where it was; rerun the same command to resume "
                "(complete runs are skipped)")
        return line, code
    if SWEEP.get("stopping"):  # this process alone got the signal, after the last job had started
        sig = signal.Signals(SWEEP["stopping"]).name
        return f"interrupted ({sig}) after every sweep job had started; they all ran to the end", 128 + SWEEP["stopping"]
    return None


class Stopped(BaseException):
    """SIGINT or SIGTERM outside a run's own handlers (while the command line is checked, modules
    import and Hydra composes, or between a sweep's jobs). Not an Interrupted, which a run's
    handlers claim; a BaseException, which no ``except Exception`` swallows."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _stop(signum, frame) -> None:
    if SWEEP.get("folder") and not SWEEP.get("stopping"):
        # A sweep's jobs run in other processes. Raising here would make joblib SIGKILL them mid-record;
        # instead no new job starts, and the running ones stop at their next record if the signal
        # reached them too (Ctrl-C, a process group, Slurm), else they finish. A second signal kills.
        SWEEP["stopping"] = signum
        mark_stopped(SWEEP["folder"], signum)
        say(f"copier-run: stopping ({signal.Signals(signum).name}): no new sweep job starts, the running ones "
            "record where they stop; a second signal kills them", err=True)
        return
    raise Stopped(signum)


def entry() -> None:
    """Console script: every job the command line asks for is checked first (one line, exit 2)."""
    global STARTED
    STARTED = False
    SWEEP_JOBS.clear()
    SWEEP.clear()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGINT, signal.SIGTERM):
            previous[s] = signal.getsignal(s)
            if previous[s] is not signal.SIG_IGN:  # an ignored signal (nohup, a background job) stays so
                signal.signal(s, _stop)
    try:
        _entry()
    except Stopped as exc:
        for s in previous:  # a second Ctrl-C while this line is printed changes nothing
            signal.signal(s, signal.SIG_IGN)
        where = ("outside a run's training; rerun the same command to finish (complete runs are skipped)"
                 if STARTED else "before the run started; nothing was written")
        say(f"copier-run: interrupted ({exc}) {where}", err=True)
        sys.exit(128 + exc.signum)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def version() -> str:
    """``copier-run --version``: the installed distribution's version (pyproject.toml's)."""
    from importlib.metadata import version as dist_version

    return f"copier-run {dist_version('copier-run')}"


def _entry() -> None:
    from copier_run import precheck

    if sys.argv[1:] in (["--version"], ["-V"]):  # before Hydra, which would read it as an override
        say(version())
        return

    sys.argv[1:] = precheck.free_kwargs(sys.argv[1:])  # env.kwargs.g=9.81 as Hydra's ++env.kwargs.g=9.81
    try:
        problem = precheck.check_command_line(CONFIGS, sys.argv[1:])
    except RunError as exc:  # damaged state met while planning (a graph or map cache): exit 1, not 2
        fail(str(exc), exc.exit_code)
    if problem:
        fail(problem)
    try:  # --cfg job shows what the run records (env.learner applied), not Hydra's composition
        shown = precheck.effective_config(CONFIGS, sys.argv[1:])
    except RunError as exc:
        fail(str(exc), exc.exit_code)
    if shown is not None:
        sys.stdout.write(shown)
        return
    main()
    failures = sweep_failures()
    if failures:
        say(f"copier-run: {failures[0]}", err=True)
        sys.exit(failures[1])


if __name__ == "__main__":
    entry()
