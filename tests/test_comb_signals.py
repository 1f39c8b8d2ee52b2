"""SIGINT and SIGTERM in the combinatorial families (MVC, path planning): a solve that a signal stopped
is never written or counted, the run stops with one line and 128 + the signal's number, its metadata
says ``interrupted``, and the same command resumes to the CSV of an uninterrupted run. Also a full
disk in a combinatorial run: one line naming the file, ``failed``, and a rerun completes.

The end-to-end tests send a real signal to a real ``copier-run`` process, with SIGINT's default
handler restored in the child as a terminal would (a background pytest hands its children SIGINT
ignored), at a moment marked by a file the run writes, never after a fixed sleep.
"""

from __future__ import annotations

import concurrent.futures
import errno
import json
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from test_cli import child_env, cli, ok, read_rows, run_cli

#: a path-planning run of one map per split, one round; labels of 3 (test: 1) CPU seconds, made in-process;
#: 12 waypoints (path_smoke's 8 make a labelled map that SCIP proves optimal in about 1 CPU s, too short a
#: window for the SIGINT below under a loaded CI: measured 1.9 CPU s at 12)
PATH = ["env=path_planning", "experiment=path_smoke", "env.rounds=1", "env.waypoints=12",
        "env.sizes={labelled: 1, unlabelled: 1, validation: 0, test: 1}", "env.label_time_limit=3",
        "env.best_time_limit=1", "env.label_jobs=1", "quiet=true"]
PATH_STEM = ("path_planning", "smoke_n12", "copier", "seed_0")
#: an MVC run of a few seconds: 2 labelled, 2 unlabelled (one round), 2 test graphs
MVC = ["env=mvc", "experiment=mvc_smoke", "env.rounds=1", "env.sizes={labelled: 2, unlabelled: 2, validation: 0, test: 2}",
       "graph_learner.steps_per_round=30", "graph_learner.bc_steps=5", "env.label_jobs=1", "quiet=true"]
MVC_STEM = ("mvc", "20-40", "copier", "seed_0")
LINE = re.compile(r"copier-run: interrupted \((SIGINT|SIGTERM)\) (.+); rerun the same command to (.+)")


def start(cwd: Path, args: list[str]) -> subprocess.Popen:
    """The CLI in the background, SIGINT's default handler restored as in a terminal."""
    cwd.mkdir(parents=True, exist_ok=True)
    out, err = open(cwd / "out", "w"), open(cwd / "err", "w")
    return subprocess.Popen([*cli(), *args], cwd=cwd, stdout=out, stderr=err, env=child_env(),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def watch(proc: subprocess.Popen, cwd: Path, marker, signum: int | None = None, timeout: float = 400) -> tuple[int, str, str]:
    """Wait until ``marker()`` is true, send ``signum`` (None: nothing), wait for the run's end; (exit
    code, stdout, stderr). The run is killed if the test fails meanwhile."""
    try:
        deadline = time.monotonic() + timeout
        while not marker():
            if proc.poll() is not None:
                raise AssertionError(f"the run ended before the marker (rc={proc.returncode}):\n{(cwd / 'err').read_text()}")
            if time.monotonic() > deadline:
                raise AssertionError("the run did not reach the marker in time")
            time.sleep(0.01)
        if signum is not None:
            proc.send_signal(signum)
        proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, (cwd / "out").read_text(), (cwd / "err").read_text()


def cpu_seconds(pid: int) -> float:
    """The CPU time a process has used (user + system), from /proc: progress that load does not stretch."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def interrupted_line(rc: int, err: str, signum: int) -> re.Match:
    """The one line on stderr (no traceback), and 128 + the signal's number."""
    assert rc == 128 + signum, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    m = LINE.fullmatch(lines[0])
    assert m and m.group(1) == signal.Signals(signum).name, lines[0]
    return m


def status(stem: Path) -> dict:
    return json.loads(stem.with_suffix(".json").read_text())


def table(stem: Path) -> list[dict]:
    """The CSV's rows without the timing column (a solve's seconds differ from run to run)."""
    return [{k: v for k, v in r.items() if k != "seconds"} for r in read_rows(stem.with_suffix(".csv"))]


def both(*jobs):
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        return [f.result() for f in [pool.submit(*job) for job in jobs]]


# ------------------------------------------------------------------------------- path planning


@pytest.fixture(scope="module")
def path_runs(tmp_path_factory):
    """A SIGINT while a label is being solved (fresh instance set), rerun to completion; a SIGTERM in
    round 1; and an uninterrupted run of the same instances and labels."""
    base = tmp_path_factory.mktemp("path_signals")
    data = base / "data"
    args = lambda name: [*PATH, f"env.data_dir={data}", f"results_dir={base / name / 'res'}"]  # noqa: E731
    stem = lambda name: base.joinpath(name, "res", *PATH_STEM)  # noqa: E731
    # The test map is labelled first (1 CPU s); once its label is on disk and the run has used another
    # 0.7 CPU s (reading the label back and building the next model take far less), SCIP is solving
    # the labelled map (about 1.9 CPU s to its proof of optimality, under the 3 s limit).
    proc, since = start(base / "sigint", args("sigint")), []

    def in_label_solve():
        if not any(data.glob("smoke/instances_0/labels_*/test_000.label.json")):
            return False
        since.append(cpu_seconds(proc.pid))
        return since[-1] - since[0] >= 0.7

    out = {"sigint": watch(proc, base / "sigint", in_label_solve, signal.SIGINT)}
    out["sigint_meta"] = status(stem("sigint"))
    out["sigint_labels"] = sorted(p.name for p in data.glob("smoke/instances_0/labels_*/*.label.json"))
    # When the MILP view's round-1 solution is on disk the QCQP view solves, then both learn (DAgger).
    in_round = lambda: (stem("sigterm").with_suffix(".solutions") / "round_1" / "milp" / "unlabelled_000.json").exists()  # noqa: E731
    sigterm = start(base / "sigterm", args("sigterm"))
    with concurrent.futures.ThreadPoolExecutor(2) as pool:  # one labels the rest, the others wait for it
        jobs = [pool.submit(run_cli, base / name, *args(name)) for name in ("ref", "sigint")]
        out["sigterm"] = watch(sigterm, base / "sigterm", in_round, signal.SIGTERM)
        for job in jobs:
            ok(job.result())
    out["sigterm_meta"] = status(stem("sigterm"))
    return out, stem


def test_path_sigint_mid_label_solve_writes_no_label_and_resumes_to_the_uninterrupted_csv(path_runs):
    out, stem = path_runs
    rc, _, err = out["sigint"]
    m = interrupted_line(rc, err, signal.SIGINT)
    assert m.group(2) == "while the instances are generated and labelled", m.group(0)
    assert "pressed CTRL-C" in out["sigint"][1]  # SCIP's own note (stdout): it was solving, and caught it
    # the labelled map's solve was stopped: no label from it (the test map's, finished before, stays)
    assert out["sigint_labels"] == ["test_000.label.json"], out["sigint_labels"]
    meta = out["sigint_meta"]
    assert meta["status"] == "interrupted" and meta["signal"] == "SIGINT" and meta["where"] == m.group(2), meta
    assert status(stem("sigint"))["status"] == "complete"
    assert table(stem("sigint")) == table(stem("ref"))


def test_path_sigterm_in_round_1_exits_143_and_is_marked_interrupted(path_runs):
    out, stem = path_runs
    rc, _, err = out["sigterm"]
    m = interrupted_line(rc, err, signal.SIGTERM)
    assert m.group(2).startswith("in round 1 "), m.group(0)
    meta = out["sigterm_meta"]
    assert meta["status"] == "interrupted" and meta["signal"] == "SIGTERM" and meta["where"] == m.group(2), meta


# ------------------------------------------------------------------------------------------ MVC


def small_disk(folder: Path) -> bool:
    """A 4 MB tmpfs at ``folder`` (root only): a disk that can really be filled. False if not allowed."""
    folder.mkdir(parents=True)
    if os.geteuid() != 0:
        return False
    return subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(folder)], capture_output=True).returncode == 0


def fill(folder: Path) -> None:
    """Write zeros to ``folder`` until the disk has no room left."""
    with open(folder / "filler", "wb", buffering=0) as f:
        try:
            while True:
                f.write(b"\0" * 65536)
        except OSError as exc:
            assert exc.errno == errno.ENOSPC, exc


@pytest.fixture(scope="module")
def mvc_runs(tmp_path_factory):
    """SIGINT and SIGTERM once round 1's last solution is on disk (the views learn next: S2V-DQN, the
    code of the old 57-line traceback), and a disk that fills up there; beside an uninterrupted run.
    The SIGINT run and the full disk's are then rerun."""
    base = tmp_path_factory.mktemp("mvc_signals")
    data = base / "data"
    args = lambda name: [*MVC, f"env.data_dir={data}", f"results_dir={base / name / 'res'}"]  # noqa: E731
    stem = lambda name: base.joinpath(name, "res", *MVC_STEM)  # noqa: E731
    disk = small_disk(base / "full" / "res")

    def last_solve(name):
        return lambda: (stem(name).with_suffix(".solutions") / "round_1" / "ilp" / "unlabelled_001.json").exists()

    def full_disk():
        if not last_solve("full")():
            return False
        fill(base / "full" / "res")
        return True

    out: dict = {}
    try:
        # started here, in the main thread (preexec_fn and threads do not mix); watched from threads
        procs = {name: start(base / name, args(name)) for name in ("sigint", "sigterm", *(["full"] if disk else []))}
        with concurrent.futures.ThreadPoolExecutor(4) as pool:  # one makes the instances, the others wait for it
            ref = pool.submit(run_cli, base / "ref", *args("ref"))
            runs = {name: pool.submit(watch, procs[name], base / name, last_solve(name), signum)
                    for name, signum in (("sigint", signal.SIGINT), ("sigterm", signal.SIGTERM))}
            full = pool.submit(watch, procs["full"], base / "full", full_disk) if disk else None
            ok(ref.result())
            out.update({name: job.result() for name, job in runs.items()})
            out["full"] = full.result() if full else None
        out["meta"] = {name: status(stem(name)) for name in ("sigint", "sigterm")}
        if disk:
            out["full_meta"] = status(stem("full"))
            (base / "full" / "res" / "filler").unlink()
        jobs = [(run_cli, base / "sigint", *args("sigint"))] + ([(run_cli, base / "full", *args("full"))] if disk else [])
        out["reruns"] = dict(zip(("sigint", "full"), both(*jobs)))
        yield out, stem
    finally:
        if disk:
            subprocess.run(["umount", str(base / "full" / "res")], capture_output=True)


@pytest.mark.parametrize("name,signum", [("sigint", signal.SIGINT), ("sigterm", signal.SIGTERM)])
def test_mvc_signal_is_one_line_and_marked_interrupted(mvc_runs, name, signum):
    out, stem = mvc_runs
    rc, _, err = out[name]
    m = interrupted_line(rc, err, signum)
    assert m.group(2).startswith("in round 1 "), m.group(0)
    meta = out["meta"][name]
    assert meta["status"] == "interrupted" and meta["signal"] == signal.Signals(signum).name, meta
    assert meta["where"] == m.group(2), meta
    # the stopped launch's seconds are written with its status: it ran round 0 and round 1's solves
    assert [set(a) for a in meta["attempts"]] == [{"started", "seconds"}] and meta["attempts"][0]["seconds"] > 0, meta
    assert meta["started"] == meta["attempts"][0]["started"] and "wall_time_s" not in meta, meta


def test_mvc_sigint_rerun_resumes_to_the_uninterrupted_csv(mvc_runs):
    out, stem = mvc_runs
    ok(out["reruns"]["sigint"])
    first, done = out["meta"]["sigint"], status(stem("sigint"))
    assert done["status"] == "complete"
    assert table(stem("sigint")) == table(stem("ref"))
    # wall_time_s counts both launches: the interrupted one as it was recorded, then the rerun
    assert len(done["attempts"]) == 2 and done["attempts"][0] == first["attempts"][0], done
    assert done["started"] == first["started"] and done["attempts"][1]["started"] > first["started"], done
    a, b = (x["seconds"] for x in done["attempts"])
    assert a > 0 and b > 0 and abs(done["wall_time_s"] - (a + b)) <= 0.011, done


def test_a_full_disk_is_one_line_naming_the_file_failed_and_a_rerun_completes(mvc_runs):
    out, stem = mvc_runs
    if out["full"] is None:
        pytest.skip("mounting a small tmpfs needs root")
    rc, _, err = out["full"]
    assert rc == 1 and "Traceback" not in err, err
    (line,) = err.strip().splitlines()
    m = re.fullmatch(r"copier-run: error: no space left on device writing (\S+); free some space and rerun the "
                     r"same command to resume", line)
    assert m and Path(m.group(1)).is_relative_to(stem("full").parent), line
    assert out["full_meta"]["status"] == "failed", out["full_meta"]
    ok(out["reruns"]["full"])
    assert status(stem("full"))["status"] == "complete"
    assert table(stem("full")) == table(stem("ref"))


# ------------------------------------------------------------------------ one solve, one signal


def _signal_in_solve(monkeypatch, signum: int, after: int = 2):
    """mvc.build_ilp with a handler that sends the process ``signum`` when SCIP focuses its
    ``after``-th node: a real signal, in the middle of a real branch-and-bound."""
    from pyscipopt import SCIP_EVENTTYPE, Eventhdlr

    from copier_run.combinatorial import mvc

    class Sender(Eventhdlr):
        seen = 0

        def eventinit(self):
            self.model.catchEvent(SCIP_EVENTTYPE.NODEFOCUSED, self)

        def eventexit(self):
            self.model.dropEvent(SCIP_EVENTTYPE.NODEFOCUSED, self)

        def eventexec(self, event):
            Sender.seen += 1
            if Sender.seen == after:
                os.kill(os.getpid(), signum)

    build = mvc.build_ilp

    def build_ilp(G, seed=0):
        m, x = build(G, seed)
        m.includeEventhdlr(Sender(), "test_sender", "sends a signal mid-solve")
        return m, x

    monkeypatch.setattr(mvc, "build_ilp", build_ilp)
    return Sender


#: a graph of 80 vertices whose minimum cover takes SCIP 11 nodes (found by trying seeds)
HARD = (3, 80, 80)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_label_solve_stopped_by_a_signal_raises_and_writes_nothing(tmp_path, monkeypatch, signum):
    from copier_run.combinatorial import mvc
    from copier_run.interrupt import Interrupted, Signals

    G = mvc.make_graph(*HARD)
    path = tmp_path / "g.edgelist"
    mvc.write_graph(G, path)
    sender = _signal_in_solve(monkeypatch, signum)
    with Signals(), pytest.raises(Interrupted) as caught:  # as a run has it
        mvc.label_graphs([path], time_limit=30)
    # the signal came when SCIP focused its second node: the solve was mid-search, not over
    assert caught.value.signum == signum and sender.seen >= 2
    assert not mvc.label_path(path).exists()  # the truncated cover is no label


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_selector_solve_stopped_by_a_signal_is_not_written_as_a_solution(tmp_path, signum):
    """The learned-node-selection solve (nodesel.solve_with_selector through a view), signalled from
    the selector's own callback: Interrupted comes out of solve_or_load and no solution file exists."""
    from copier_run.combinatorial import experiment, mvc, nodesel
    from copier_run.combinatorial.mvc_run import MVC as PROBLEM
    from copier_run.combinatorial.mvc_views import Graph, _decode_cover
    from copier_run.interrupt import Interrupted, Signals

    G = mvc.make_graph(*HARD)
    G.graph["name"] = "g"
    inst = Graph("g", tmp_path / "g.edgelist", G)

    class Signalling(nodesel.RankedNodesel):
        calls = 0

        def nodeselect(self):
            Signalling.calls += 1
            if Signalling.calls == 2:
                os.kill(os.getpid(), signum)
            return super().nodeselect()

    def solve():
        sel = Signalling("oracle", target={f"x_{v}": 1.0 for v in G.nodes()}, collect=False)
        res = nodesel.solve_with_selector(mvc.build_ilp(G)[0], sel, 100_000)
        return _decode_cover(inst, res, "ilp")

    plan = experiment.CombPlan(None, tmp_path / "seed_0", tmp_path, PROBLEM)
    with Signals(), pytest.raises(Interrupted) as caught:
        experiment.solve_or_load(plan, 1, "ilp", inst, solve)
    assert caught.value.signum == signum and Signalling.calls >= 2
    assert not experiment.solution_path(plan, 1, "ilp", "g").exists()
    assert not list(tmp_path.rglob("*.json"))


def test_a_signal_inside_a_scip_callback_is_deferred_to_the_next_record_write():
    """SCIP calls its event handler's exit while freeing a model, after the solve's own handler is
    gone: a signal whose handler ran there raised inside C (SCIP printed 'Exception ignored' and its
    errors, and the run a traceback). It waits for the next critical() exit instead."""
    import os
    import signal

    from copier_run import interrupt
    from copier_run.combinatorial import solving
    from copier_run.interrupt import Interrupted, Signals

    assert solving._Watch.eventexit.__code__ in interrupt.CALLBACKS  # SCIP's callbacks are registered

    def callback():  # stands for one of them (a _Watch needs a live SCIP model): a signal arrives inside
        os.kill(os.getpid(), signal.SIGINT)
        return "returned"

    interrupt.CALLBACKS.add(callback.__code__)
    try:
        with Signals() as s:
            assert callback() == "returned"  # the handler ran in there and raised nothing
            assert s.pending == signal.SIGINT
            with pytest.raises(Interrupted) as exc:
                with s.critical():
                    pass
        assert exc.value.signum == signal.SIGINT
        with Signals():  # outside a callback the signal still raises at once
            with pytest.raises(Interrupted):
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(100):
                    pass
    finally:
        interrupt.CALLBACKS.discard(callback.__code__)


def test_a_run_killed_outright_after_round_0_keeps_round_0s_seconds(tmp_path):
    """SIGKILL (nothing to catch) once round 1 has begun: the metadata holds round 0's seconds, written
    when its models were (at 400-500 round 0 is hours; before, a killed launch counted from round 1's end)."""
    stem = tmp_path.joinpath("res", *MVC_STEM)
    proc = start(tmp_path, [*MVC, f"env.data_dir={tmp_path / 'data'}", f"results_dir={tmp_path / 'res'}"])
    round_1 = stem.with_suffix(".solutions") / "round_1"
    rc, _, err = watch(proc, tmp_path, lambda: round_1.exists() and any(round_1.rglob("*.json")), signal.SIGKILL)
    assert rc == -signal.SIGKILL, err
    meta = status(stem)
    assert meta["status"] == "running" and len(meta["attempts"]) == 1, meta
    assert meta["attempts"][0]["seconds"] > 0, meta


def test_a_launch_killed_outright_during_the_test_solves_keeps_their_seconds(shared_runs, tmp_path, monkeypatch):
    """The metadata is written after every new solve, so a launch killed outright (here SystemExit, which
    no handler of the run catches, as SIGKILL) keeps the seconds of the solves it finished: a baseline
    spends its whole run in the test solves (at 400-500, 45 solves of about 5 minutes)."""
    from copier_run.combinatorial import experiment, mvc_run
    from copier_run.config import load_saved

    shared = shared_runs.get("mvc-tiny")
    cfg = load_saved(shared.res.joinpath("mvc", "20-40", "copier", "seed_0.yaml"))
    cfg.method, cfg.results_dir, cfg.quiet = "scip", str(tmp_path / "res"), True
    plan = mvc_run.make_mvc_plan(cfg)
    solve, calls = plan.problem.baseline, []

    def slow_then_killed(p, inst):
        calls.append(inst.name)
        if len(calls) == 2:
            raise SystemExit(137)
        time.sleep(2.0)  # the first test solve: 2 s of this launch that only a per-solve write keeps
        return solve(p, inst)

    monkeypatch.setattr(plan.problem, "baseline", slow_then_killed)
    with pytest.raises(SystemExit):
        experiment.run(plan)
    meta = status(plan.stem)
    assert meta["status"] == "running" and len(meta["attempts"]) == 1, meta
    assert meta["attempts"][0]["seconds"] >= 2.0, meta
