"""Control records that can be trusted: derived CSV columns checked, damaged metadata and checkpoints,
a full disk, an endless episode refused, and nothing written to the system temp folder.

Runs are made in this process (``runner.run`` on a composed plan, or the console entry point via
``run_entry``): every case here is about files on disk, not about process boundaries.
"""

from __future__ import annotations

import errno
import json
import shutil
import sys
import tempfile
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from copier_run import records
from copier_run.control import runner
from copier_run.cli import CONFIGS
from copier_run.errors import ConfigError, DamagedError
from copier_run.interrupt import Interrupted
from copier_run.families import make_plan
from test_cli import TINY, Result, assert_one_line_naming, read_rows, run_entry, snapshot, without_wall

#: TINY (4096 steps, batch 64 x 4 = 256 per view and iteration, two views: 2048 / 256 = 8
#: iterations), evaluated at iterations 3, 6 and 8 (the last) on one episode, checkpointed at 4 and 8
ARGS = [*TINY, "eval_every=3", "eval_episodes=1", "checkpoint_every=4"]
N = 8


def plan_for(res: Path, args: list[str]):
    overrides = [*args, f"results_dir={res}"]
    with initialize_config_dir(CONFIGS, version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    return make_plan(cfg, overrides)


def stem(res: Path) -> Path:
    return res / "acrobot" / "first_second" / "copier" / "seed_0"


def interrupt_at(monkeypatch, stop: int) -> None:
    """A SIGINT as iteration ``stop`` begins (rows 1..stop-1 are on disk), as Ctrl-C would."""
    real = runner.iteration

    def iteration(plan, agents, it, timing):
        if it == stop:
            raise Interrupted(2)
        return real(plan, agents, it, timing)

    monkeypatch.setattr(runner, "iteration", iteration)


@pytest.fixture(scope="module")
def complete(tmp_path_factory) -> Path:
    """ARGS run to the end: its results_dir."""
    res = tmp_path_factory.mktemp("complete") / "res"
    assert runner.run(plan_for(res, ARGS)) == "done"
    return res


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory) -> Path:
    """ARGS stopped as iteration 7 began: rows 1..6 on disk, the checkpoint at iteration 4."""
    res = tmp_path_factory.mktemp("interrupted") / "res"
    with pytest.MonkeyPatch.context() as mp:
        interrupt_at(mp, 7)
        with pytest.raises(Interrupted):
            runner.run(plan_for(res, ARGS))
    assert [p.name for p in stem(res).with_suffix(".ckpt").iterdir()] == ["iter_000004"]
    assert max(int(r["iteration"]) for r in read_rows(stem(res).with_suffix(".csv"))) == 6
    return res


def cli_run(cwd: Path, args: list[str], capsys, monkeypatch) -> Result:
    """The console entry point in this process, as test_cli.run_entry, but a run that works returns
    from it (exit 0) instead of raising SystemExit."""
    from copier_run import cli as cli_module

    cwd.mkdir(parents=True, exist_ok=True)
    argv = [*args, f"results_dir={cwd / 'res'}"]
    monkeypatch.chdir(cwd)
    monkeypatch.setattr(sys, "argv", ["copier-run", *argv])
    capsys.readouterr()
    try:
        cli_module.entry()
        code = 0
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return Result(argv, cwd, cwd / "res", code, out.out, out.err)


def copy_of(res: Path, tmp_path: Path) -> Path:
    shutil.copytree(res, tmp_path / "res")
    return tmp_path / "res"


def edit(csv: Path, lineno: int, column: str, value: str) -> str:
    """Set ``column`` of line ``lineno`` (1 = the header) to ``value``; returns the old value."""
    lines = csv.read_text().split("\n")
    fields = lines[lineno - 1].split(",")
    i = records.COLUMNS.index(column)
    old, fields[i] = fields[i], value
    lines[lineno - 1] = ",".join(fields)
    csv.write_text("\n".join(lines))
    return old


def files(res: Path) -> dict[str, bytes]:
    """Every file of a results folder but the lock file (made and released by every launch)."""
    return {k: v for k, v in snapshot(res).items() if not k.endswith(".lock")}


# ---------------------------------------------------------------- 1. derived columns are schema

#: line 10 is iteration 5, view A (line 1 the header, then A and B per iteration: 1 + 2 x 4 + 1).
#: Iteration 5 of view A has trained 5 x 64 x 4 = 1280 steps, the run 5 x (256 + 256) = 2560;
#: CoPiEr's interactive exchange gives every view targets every iteration, so lam is Acrobot's
#: env.lam (0.003) and no teacher is named; 5 is not evaluated (3, 6, 8 are): its returns are nan.
EDITS = [
    ("timesteps", "1280", "99999"),
    ("total_timesteps", "2560", "2561"),
    ("lam", "0.003", "0.03"),
    ("teacher", "", "B"),
    ("return_mean", "nan", "-100.0"),
    ("stoch_return_std", "nan", "0.0"),
]


@pytest.mark.parametrize("column,was,value", EDITS)
def test_an_edited_derived_column_of_a_complete_run_is_refused(complete, tmp_path, capsys, monkeypatch, column, was, value):
    res = copy_of(complete, tmp_path)
    csv = stem(res).with_suffix(".csv")
    assert edit(csv, 10, column, value) == was
    before = files(res)
    # the final checkpoint (8) cannot give back row 5: refused, not "complete", nothing changed
    with pytest.raises(DamagedError) as exc:
        runner.inspect(plan_for(res, ARGS))
    msg = str(exc.value)
    assert f"{csv}: line 10 has {column}=" in msg and value in msg and "iteration 5 of view A" in msg, msg
    assert "overwrite=true" in msg, msg
    if column == "timesteps":  # the case through the command line (the same path for every column)
        r = cli_run(tmp_path, [*ARGS, "quiet=false"], capsys, monkeypatch)
        assert r.returncode == 1 and "Traceback" not in r.output, r.describe()
        (line,) = r.stderr.strip().splitlines()
        assert line == f"copier-run: error: {msg}" and "complete" not in r.stdout, r.describe()
    assert files(res) == before


def test_an_edited_step_count_after_the_checkpoint_is_repaired(interrupted, complete, tmp_path, capsys, monkeypatch):
    res = copy_of(interrupted, tmp_path)
    csv = stem(res).with_suffix(".csv")
    assert edit(csv, 10, "timesteps", "99999") == "1280"  # iteration 5: after the checkpoint at 4
    r = cli_run(tmp_path, [*ARGS, "quiet=false"], capsys, monkeypatch)
    assert r.returncode == 0 and "Traceback" not in r.output, r.describe()
    assert f"repairing {csv}: line 10 has timesteps=99999" in r.stdout, r.describe()
    rows = read_rows(csv)
    assert [int(r["timesteps"]) for r in rows] == [it * 64 * 4 for it in range(1, N + 1) for _ in "AB"]
    assert without_wall(rows) == without_wall(read_rows(stem(complete).with_suffix(".csv")))


def test_trajectory_exchange_on_a_linear_schedule_lam_follows_the_teacher(tmp_path):
    """The other exchange: lam is the scheduled weight in the rows of views a teacher handed
    demonstrations to, else 0; a fresh run passes its own check, an edited lam does not.
    CartPole's short episodes end within an iteration, so there are teachers."""
    args = [*TINY, "env=gym", "env.id=CartPole-v1", "total_timesteps=2048", "eval_every=4", "eval_episodes=1",
            "exchange=trajectory", "lam=0.1", "lam_schedule=linear", "lam_final=0.3"]
    plan = plan_for(tmp_path, args)
    assert runner.run(plan) == "done"
    assert runner.inspect(plan_for(tmp_path, args)).kind == "complete"
    rows = read_rows(plan.paths.csv)
    n = 2048 // 2 // 256  # 4 iterations
    for r in rows:
        it = int(r["iteration"])
        scheduled = 0.1 + (0.3 - 0.1) * (it - 1) / (n - 1)  # lam at the first iteration to lam_final at the last
        assert float(r["lam"]) == (scheduled if r["teacher"] else 0.0), r
        assert r["teacher"] in ("", "A", "B") and r["teacher"] != r["view"], r
    taught = [i for i, r in enumerate(rows) if r["teacher"]]
    assert taught, "no iteration had a teacher: the case is not exercised"
    edit(plan.paths.csv, taught[0] + 2, "lam", "0.0")  # +2: the header, and lines count from 1
    with pytest.raises(DamagedError, match=f"line {taught[0] + 2} has lam=0.0"):
        runner.inspect(plan_for(tmp_path, args))


# ---------------------------------------------------------------- 2. damaged metadata


@pytest.mark.parametrize("text,words", [("{{{", "it is not JSON"), ("[1,2]", "it is not a JSON object")])
def test_damaged_metadata_is_rewritten_from_the_csv_and_checkpoint(complete, tmp_path, capsys, text, words):
    """The metadata only says whether the run finished; the CSV and the final checkpoint hold the
    run, so a rerun resumes from that checkpoint (training nothing) and writes the metadata anew."""
    res = copy_of(complete, tmp_path)
    meta = stem(res).with_suffix(".json")
    meta.write_text(text)
    csv_before = stem(res).with_suffix(".csv").read_bytes()
    capsys.readouterr()
    assert runner.run(plan_for(res, [*ARGS, "quiet=false"])) == "done"
    out = capsys.readouterr().out
    assert f"repairing {meta}: {words}" in out and "checkpoint at iteration 8" in out, out
    assert stem(res).with_suffix(".csv").read_bytes() == csv_before
    saved = json.loads(meta.read_text())
    assert saved["status"] == "complete" and saved["iterations"] == N
    assert runner.inspect(plan_for(res, ARGS)).kind == "complete"


# ---------------------------------------------------------------- 3. damaged checkpoint


@pytest.mark.parametrize("name,damage", [("A.zip", b"not a zip file"), ("state.pkl", b"")])
def test_a_damaged_checkpoint_is_refused_before_anything_is_cut(interrupted, tmp_path, name, damage):
    res = copy_of(interrupted, tmp_path)
    ckpt = stem(res).with_suffix(".ckpt") / "iter_000004"
    (ckpt / name).write_bytes(damage)
    before = files(res)  # rows 1..6: a resume from 4 would cut 5 and 6
    with pytest.raises(DamagedError) as exc:
        runner.run(plan_for(res, ARGS))
    msg = str(exc.value)  # the CLI prints "copier-run: error: <msg>" and exits 1
    assert exc.value.exit_code == 1 and "\n" not in msg, msg
    assert msg.startswith(f"{ckpt / name}: the checkpoint cannot be loaded"), msg
    assert f"delete {ckpt}" in msg and "overwrite=true" in msg, msg
    assert files(res) == before, "a refused resume changed files"


# ---------------------------------------------------------------- 4. a full disk


def full_disk_at(monkeypatch, it: int, meta_too: bool) -> None:
    """ENOSPC as iteration ``it``'s rows are appended (half their text reaches the file); with
    ``meta_too`` every later write fails as well (the metadata cannot be marked)."""
    full = {"on": False}
    real_append, real_write = records.CsvLog.append, records._atomic_write

    def append(self, rows):
        if rows[0]["iteration"] != it:
            return real_append(self, rows)
        full["on"] = True
        size = self.path.stat().st_size
        real_append(self, rows)
        text = self.path.read_text()
        self.path.write_text(text[: size + (len(text) - size) // 2])
        raise OSError(errno.ENOSPC, "No space left on device")

    def atomic_write(path, text):
        if full["on"] and meta_too:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_write(path, text)

    monkeypatch.setattr(records.CsvLog, "append", append)
    monkeypatch.setattr(records, "_atomic_write", atomic_write)


def test_a_full_disk_fails_in_one_line_marks_failed_and_the_rerun_completes(complete, tmp_path, capsys):
    with pytest.MonkeyPatch.context() as mp:
        full_disk_at(mp, 6, meta_too=False)
        r = cli_run(tmp_path, [*ARGS, "quiet=false"], capsys, mp)
    csv = stem(r.res).with_suffix(".csv")
    assert r.returncode == 1 and "Traceback" not in r.output, r.describe()
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(f"copier-run: error: cannot write {csv}: No space left on device;"), line
    assert "seed_0.json is marked failed" in line and "resume from the checkpoint at iteration 4" in line, line
    assert json.loads(stem(r.res).with_suffix(".json").read_text())["status"] == "failed"

    # space freed: the rerun repairs the half-written rows and ends as an uninterrupted run
    capsys.readouterr()
    assert runner.run(plan_for(r.res, [*ARGS, "quiet=false"])) == "done"
    out = capsys.readouterr().out
    assert "repairing" in out and "resuming at iteration 5" in out, out
    assert without_wall(read_rows(csv)) == without_wall(read_rows(stem(complete).with_suffix(".csv")))
    assert json.loads(stem(r.res).with_suffix(".json").read_text())["status"] == "complete"


def test_a_full_disk_that_fails_the_metadata_too_is_still_one_line(tmp_path, monkeypatch):
    """Errno 28 twice: the metadata write fails too (it stays "running", best effort), and says so."""
    full_disk_at(monkeypatch, 2, meta_too=True)
    plan = plan_for(tmp_path / "res", ARGS)
    with pytest.raises(runner.WriteFailed) as exc:
        runner.run(plan)
    msg = str(exc.value)
    assert exc.value.exit_code == 1 and "\n" not in msg, msg
    assert msg.startswith(f"cannot write {plan.paths.csv}: No space left on device;"), msg
    assert "seed_0.json could not be marked failed either" in msg and "start it again (no checkpoint yet)" in msg, msg
    assert json.loads(plan.paths.meta.read_text())["status"] == "running"


# ---------------------------------------------------------------- 5. an episode without end


def test_max_episode_steps_must_be_a_positive_integer(tmp_path, capsys, monkeypatch):
    """-1 is gymnasium's "no time limit": Pendulum never ends an episode, so the first evaluation
    would never end. Checked through make_plan first: the old code would hang in the CLI call."""
    bad = ["env=gym", "env.id=Pendulum-v1", "+env.kwargs.max_episode_steps=-1"]
    with pytest.raises(ConfigError, match="max_episode_steps=-1: must be a positive integer"):
        plan_for(tmp_path / "res", [*TINY, *bad])
    r = cli_run(tmp_path / "cli", [*TINY, *bad], capsys, monkeypatch)
    assert_one_line_naming(r, "env.kwargs.max_episode_steps", "-1")
    plan_for(tmp_path / "res", [*TINY, "env=gym", "env.id=Pendulum-v1", "+env.kwargs.max_episode_steps=50"])  # accepted


# ---------------------------------------------------------------- 6. nothing outside results


def test_a_run_writes_nothing_to_the_system_temp_folder(tmp_path, monkeypatch):
    """SB3's configure(folder=None) made an empty SB3-<date> folder there for every policy built."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr(tempfile, "tempdir", None)  # gettempdir() reads TMPDIR again
    assert tempfile.gettempdir() == str(tmp)
    args = [*TINY, "total_timesteps=512", "logger=tensorboard"]  # one iteration per view, TensorBoard on
    assert runner.run(plan_for(tmp_path / "res", args)) == "done"
    assert list(tmp.iterdir()) == []
    assert (stem(tmp_path / "res").with_suffix(".tb") / "A").is_dir()
