"""docs/extending.md runs: every example block of the page is executed here, and what it makes is
checked against values computed by hand in this file, so the page cannot rot unnoticed.

The page's conventions (change them together with this file):

- Each numbered section (``## 1. ...``) runs alone, in a fresh temporary folder: the folder its
  commands run from. Its fenced blocks are taken in the page's order:

  - a block whose info string has ``file=PATH`` (```` ```python file=toy_family.py ````,
    ```` ```yaml file=configs/views/halves.yaml ````) is written to PATH;
  - a ```` ```diff ```` block is applied with ``git apply``;
  - a ```` ```console ```` block holds commands, each a line ``$ <command>`` (shell words; leading
    ``NAME=value`` words are its environment; ``copier-run`` is the console script, ``python`` this
    interpreter). The lines after a command are output it must print: each is a whole line of its
    stdout + stderr or, ending in ``...``, the start of one. It must exit 0, or with the code that
    ``exit=N`` in the info string names;
  - a ```` ```pycon ```` block is a doctest session, run in that folder.

  Any other fenced block in a numbered section fails the test: an example that nobody runs can rot.
- A section that writes under ``copier_run/`` or ``configs/``, or applies a diff, edits the package.
  Its folder starts as a copy of this repository's ``copier_run/`` and ``configs/``, which stands in
  for the editable install (``make install``). Otherwise the package is this repository's, and a
  command's ``PYTHONPATH`` entries (``.``) come before it.
- The ``copier-run`` commands of a section that does not edit the package run in a fork of this
  process (tests/forkrun.py, as test_cli.run_cli does), with their ``PYTHONPATH`` entries on the
  module path. Every other command runs as a new process.

Each section is run once (module fixtures); the runs are tiny (128 env steps, a toy family of 16
instances).
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import os
import pickle
import re
import shlex
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import pytest

import forkrun
from copier_run.records import COLUMNS
from test_cli import Result, child_env, cli, ok

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "extending.md"
TIMEOUT = 300
SECTIONS = {1: "A view split", 2: "A learner", 3: "A gymnasium env", 4: "A new combinatorial family"}
RUNNABLE = ("console", "diff", "pycon")


# ----------------------------------------------------------------------------- reading the page


@dataclass
class Block:
    lang: str
    attrs: dict[str, str]
    text: str
    line: int  # where the block starts in the page (for messages)

    @property
    def where(self) -> str:
        return f"docs/extending.md:{self.line}"


@dataclass
class Section:
    number: int
    title: str
    blocks: list[Block] = field(default_factory=list)

    @property
    def edits_package(self) -> bool:
        return any(b.lang == "diff" or b.attrs.get("file", "").startswith(("copier_run/", "configs/"))
                   for b in self.blocks)


def read_page() -> tuple[dict[int, Section], list[Block]]:
    """The numbered sections with their fenced blocks, and the blocks outside them."""
    sections: dict[int, Section] = {}
    outside: list[Block] = []
    current = None
    lines = DOC.read_text(encoding="utf-8").split("\n")
    i = 0
    while i < len(lines):
        line = lines[i]
        heading = re.match(r"## (\d+)\. (.+)", line)
        if heading:
            current = sections.setdefault(int(heading.group(1)), Section(int(heading.group(1)), heading.group(2)))
        elif line.startswith("## "):
            current = None
        elif line.startswith("```"):
            info = line[3:].split()
            start, body = i + 1, []
            i += 1
            while not lines[i].startswith("```"):
                body.append(lines[i])
                i += 1
            attrs = dict(word.split("=", 1) for word in info[1:])
            block = Block(info[0] if info else "", attrs, "\n".join(body) + "\n", start)
            (current.blocks if current else outside).append(block)
        i += 1
    return sections, outside


# ----------------------------------------------------------------------------- running a section


@dataclass
class Ran:
    """A section as run: its folder and each command's Result, in the page's order."""

    folder: Path
    results: list[Result]
    pycon: list[str]


def expected_lines(result: Result, lines: list[str], block: Block) -> None:
    got = [line.rstrip() for line in result.output.splitlines()]
    for want in lines:
        if want.endswith("..."):
            assert any(g.startswith(want[:-3]) for g in got), f"{block.where}: no line starts with {want[:-3]!r}\n{result.describe()}"
        else:
            assert want.rstrip() in got, f"{block.where}: no line {want!r}\n{result.describe()}"


def run_command(section: Section, folder: Path, command: str) -> Result:
    words = shlex.split(command)
    env_words = []
    while words and re.match(r"[A-Z_][A-Z0-9_]*=", words[0]):
        env_words.append(words.pop(0))
    assigned = dict(w.split("=", 1) for w in env_words)
    assert set(assigned) <= {"PYTHONPATH"}, f"unexpected environment {assigned}"
    user_path = [str((folder / p).resolve()) for p in assigned.get("PYTHONPATH", "").split(os.pathsep) if p]
    package = folder if section.edits_package else ROOT
    program, args = words[0], words[1:]
    assert program in ("copier-run", "python"), f"unexpected program {program!r} in {command!r}"
    env = child_env()
    env["PYTHONPATH"] = os.pathsep.join([*user_path, str(package)])
    if program == "copier-run" and not section.edits_package and forkrun.ENABLED:
        forkrun.preload()
        saved = list(sys.path)
        sys.path[:0] = user_path  # what PYTHONPATH does for the console script
        try:
            code, out, err = forkrun.run(folder, args, env, TIMEOUT)
        finally:
            sys.path[:] = saved
    else:
        argv = [*cli(), *args] if program == "copier-run" else [sys.executable, *args]
        p = subprocess.run(argv, cwd=folder, capture_output=True, text=True, timeout=TIMEOUT, env=env)
        code, out, err = p.returncode, p.stdout, p.stderr
    return Result(args, folder, folder / "results", code, out, err)


def run_section(number: int, base: Path) -> Ran:
    section = read_page()[0][number]
    folder = base / "work"
    folder.mkdir(parents=True)
    if section.edits_package:
        for name in ("copier_run", "configs"):
            shutil.copytree(ROOT / name, folder / name, ignore=shutil.ignore_patterns("__pycache__"))
    package = folder if section.edits_package else ROOT
    results, pycon = [], []
    for n, block in enumerate(section.blocks):
        if "file" in block.attrs:
            path = folder / block.attrs["file"]
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(block.text, encoding="utf-8")
        elif block.lang == "diff":
            p = subprocess.run(["git", "apply", "-"], cwd=folder, input=block.text, capture_output=True, text=True)
            assert p.returncode == 0, f"{block.where}: the diff does not apply: {p.stderr}"
        elif block.lang == "pycon":
            session = base / f"session_{n}.txt"
            session.write_text(block.text, encoding="utf-8")
            env = child_env()
            env["PYTHONPATH"] = str(package)
            p = subprocess.run([sys.executable, "-m", "doctest", str(session)], cwd=folder, capture_output=True,
                               text=True, timeout=TIMEOUT, env=env)
            assert p.returncode == 0, f"{block.where}: the session does not give what the page shows:\n{p.stdout}{p.stderr}"
            pycon.append(block.text)
        elif block.lang == "console":
            code = int(block.attrs.get("exit", 0))
            commands: list[tuple[str, list[str]]] = []
            for line in block.text.rstrip("\n").split("\n"):
                if line.startswith("$ "):
                    commands.append((line[2:], []))
                else:
                    assert commands, f"{block.where}: output before any command"
                    commands[-1][1].append(line)
            for command, lines in commands:
                r = run_command(section, folder, command)
                assert r.returncode == code, f"{block.where}: exit {r.returncode}, not {code}\n{r.describe()}"
                if code == 0:
                    ok(r)
                else:
                    assert "Traceback" not in r.output, r.describe()
                expected_lines(r, lines, block)
                results.append(r)
        else:
            pytest.fail(f"{block.where}: a {block.lang or 'plain'} block that this test does not run")
    return Ran(folder, results, pycon)


@pytest.fixture(scope="module")
def section1(tmp_path_factory):
    return run_section(1, tmp_path_factory.mktemp("views"))


@pytest.fixture(scope="module")
def section2(tmp_path_factory):
    return run_section(2, tmp_path_factory.mktemp("learner"))


@pytest.fixture(scope="module")
def section3(tmp_path_factory):
    return run_section(3, tmp_path_factory.mktemp("env"))


@pytest.fixture(scope="module")
def section4(tmp_path_factory):
    return run_section(4, tmp_path_factory.mktemp("family"))


# ----------------------------------------------------------------------------- helpers on the records


def read_csv(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames), list(reader)


def control_rows_ok(csv_path: Path, batch: int, n_views: int, iterations: int) -> list[dict]:
    """The control CSV's header and rows as a run of ``iterations`` per view must have them (a
    hand count: view A then B per iteration, ``it x batch`` steps per view, evaluated only last)."""
    header, rows = read_csv(csv_path)
    assert header == COLUMNS
    views = "ABCD"[:n_views]
    assert [(int(r["iteration"]), r["view"]) for r in rows] == [(it, v) for it in range(1, iterations + 1) for v in views]
    for r in rows:
        it = int(r["iteration"])
        assert int(r["timesteps"]) == it * batch and int(r["total_timesteps"]) == it * batch * n_views
        evaluated = it == iterations  # eval_every 10 > iterations: only the last iteration is evaluated
        assert math.isnan(float(r["return_mean"])) != evaluated, r
    return rows


def input_size(ckpt: Path, view: str) -> int:
    """The observation size of a view's policy, as its checkpoint (SB3 zip) records it."""
    with zipfile.ZipFile(ckpt / f"{view}.zip") as z:
        data = json.loads(z.read("data"))
    return data["observation_space"]["_shape"][0]


def planned_views(folder: Path, package: Path, overrides: list[str]) -> list[list[int]]:
    """The kept indices of each view that ``copier-run <overrides>`` plans (the same planning the CLI
    does before a run), computed by the package in ``package``."""
    code = ("import json, sys; from copier_run.cli import CONFIGS; from copier_run.precheck import plan_job; "
            "problem, plan = plan_job(CONFIGS, sys.argv[1:]); assert problem is None, problem; "
            "print(json.dumps([list(v.indices) for v in plan.views]))")
    env = child_env()
    env["PYTHONPATH"] = str(package)
    p = subprocess.run([sys.executable, "-c", code, *overrides], cwd=folder, capture_output=True, text=True,
                       timeout=TIMEOUT, env=env)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------------------- the tests


def test_the_page_has_its_four_sections_and_runs_every_block():
    """The page's numbered sections are the four of issue 18, each with a command that runs; every
    fenced block on the page is one of the kinds this file runs (none is left to rot)."""
    sections, outside = read_page()
    assert {n: s.title for n, s in sections.items()} == SECTIONS
    assert not outside, [b.where for b in outside]
    for s in sections.values():
        for b in s.blocks:
            assert "file" in b.attrs or b.lang in RUNNABLE, f"{b.where}: {b.lang} block without file="
        assert any(b.lang == "console" for b in s.blocks), s.title
    assert [s.edits_package for s in sections.values()] == [True, True, False, False]  # what the page says


def test_view_split_index_lists_and_a_named_rule(section1):
    """Section 1: the views file gives view A coordinates 0 and 2 and view B 1 and 3; the new rule
    halves gives the sizes the page says (hand values for n = 4, 5, 6); both runs completed with
    two-input policies, in folders named by the split; the repository's own views are unchanged."""
    folder = section1.folder
    code = ("import json; from copier_run.control.views import SPLITS, split_indices; "
            "print(json.dumps(['halves' in SPLITS, [split_indices('halves', n) for n in (4, 5, 6)]]))")
    env = child_env()
    env["PYTHONPATH"] = str(folder)
    p = subprocess.run([sys.executable, "-c", code], cwd=folder, capture_output=True, text=True, env=env, timeout=TIMEOUT)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout) == [True, [[[0, 1], [2, 3]], [[0, 1], [2, 3, 4]], [[0, 1, 2], [3, 4, 5]]]]
    from copier_run.control.views import SPLITS

    assert "halves" not in SPLITS  # the edits went to the copy only

    common = ["env=gym", "env.id=CartPole-v1"]
    assert planned_views(folder, folder, ["hydra.searchpath=[file://my_configs]", "views=positions", *common]) == [[0, 2], [1, 3]]
    assert planned_views(folder, folder, ["views=halves", *common]) == [[0, 1], [2, 3]]
    for split in ("custom-a0_2-b1_3", "halves"):
        stem = folder / "results/runs/CartPole-v1" / split / "copier" / "seed_0"
        control_rows_ok(stem.with_suffix(".csv"), batch=16 * 2, n_views=2, iterations=2)
        ckpt = stem.with_suffix(".ckpt") / "iter_000002"
        assert (input_size(ckpt, "A"), input_size(ckpt, "B")) == (2, 2)


def test_learner_reinforce_trains_view_b_without_a_baseline(section2):
    """Section 2: learner_b=reinforce gave view B the new learner and view A kept pg. In the final
    checkpoint A's linear baseline has been fitted (each CartPole episode ends within 20 steps, so
    both envs of A finished one in its 32 steps), while B's was never fitted (Reinforce's values are
    0 and it refits nothing), which is what tells the two learners apart."""
    stem = section2.folder / "results/runs/CartPole-v1/odd_even/copier/seed_0"
    control_rows_ok(stem.with_suffix(".csv"), batch=16 * 2, n_views=2, iterations=2)
    import yaml

    record = yaml.safe_load(stem.with_suffix(".yaml").read_text())
    assert (record["learner"]["algo"], record["learner_b"]["algo"]) == ("pg", "reinforce")
    assert (record["learner_b"]["n_steps"], record["learner_b"]["n_envs"]) == (16, 2)
    with open(stem.with_suffix(".ckpt") / "iter_000002" / "state.pkl", "rb") as f:
        agents = pickle.load(f)["agents"]
    assert agents["A"]["model"]["baseline_coeffs"] is not None
    assert agents["B"]["model"]["baseline_coeffs"] is None and agents["B"]["model"]["episodes"] is None


def test_gym_env_reach1d_runs_from_its_id_and_from_an_env_file(section3):
    """Section 3: the custom env was made from ``reach_env:Reach1D-v0`` (once the module was on the
    path): the CSV has the records' columns and the hand-counted rows, each view's policy takes 2 of
    the 4 coordinates (odd_even), and the evaluated 20-step returns lie in [-40, 0] (reward
    -|x - g| >= -2 per step). The env file's run recorded its id, lam and keywords."""
    runs = section3.folder / "results/runs/reach_env:Reach1D-v0/odd_even/copier"
    for seed in (0, 1):
        rows = control_rows_ok(runs / f"seed_{seed}.csv", batch=16 * 2, n_views=2, iterations=2)
        for r in rows[-2:]:
            assert -40.0 <= float(r["return_mean"]) <= 0.0 and -40.0 <= float(r["stoch_return_mean"]) <= 0.0
        ckpt = runs / f"seed_{seed}.ckpt" / "iter_000002"
        assert (input_size(ckpt, "A"), input_size(ckpt, "B")) == (2, 2)
    import yaml

    by_id, by_file = (yaml.safe_load((runs / f"seed_{s}.yaml").read_text()) for s in (0, 1))
    assert by_id["env"]["id"] == by_file["env"]["id"] == "reach_env:Reach1D-v0"
    assert (by_id["lam"], by_file["lam"]) == (0.1, 0.05)  # gym.yaml's, and the env file's
    assert by_id["env"]["kwargs"] == by_file["env"]["kwargs"] == {"step_size": 0.2}


@pytest.fixture()
def toy(section4):
    """The page's toy_family.py as a module (it registers nothing on import)."""
    spec = importlib.util.spec_from_file_location("extending_toy_family", section4.folder / "toy_family.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        del sys.modules[spec.name]


def test_toy_round_by_hand(toy):
    """Algorithm 2 on three hand-made instances, both views at theta 4 (each solution below worked
    out by hand from the rule "take each item of weight <= theta in reading order until 3, then
    fill up in reading order"): the strictly better view teaches the other, a tie teaches nothing,
    exchange.to=both teaches every view the best solution, Final is the better view's, and a
    solution the checker refuses never teaches."""
    from copier_run.combinatorial.cotrain import cotrain_round, exchange
    from copier_run.combinatorial.experiment import final_of

    a = toy.Items("a", (5, 1, 4, 2, 9, 3))  # scan: 1, 2, 3 (1+4+2 = 7); reverse: 5, 3, 2 (3+2+4 = 9)
    b = toy.Items("b", (4, 4, 4, 1, 1, 1))  # scan: 0, 1, 2 (12); reverse: 5, 4, 3 (3)
    c = toy.Items("c", (2, 8, 1, 7, 3, 6))  # scan: 0, 2, 4 (6); reverse: 4, 2, 0 (6): a tie

    def views():
        scan, reverse = toy.ThresholdView("scan", 3, reverse=False), toy.ThresholdView("reverse", 3, reverse=True)
        scan.theta = reverse.theta = 4.0
        return scan, reverse

    scan, reverse = views()
    out = cotrain_round([scan, reverse], [a, b, c], 1, lambda v, inst: v.solve(inst))
    got = [(r.instance, r.method, r.objective, r.solution) for r in out]
    assert got == [("a", "scan", 7.0, [1, 2, 3]), ("a", "reverse", 9.0, [2, 3, 5]),
                   ("b", "scan", 12.0, [0, 1, 2]), ("b", "reverse", 3.0, [3, 4, 5]),
                   ("c", "scan", 6.0, [0, 2, 4]), ("c", "reverse", 6.0, [0, 2, 4])]
    # scan was taught b's [3, 4, 5] (heaviest item 1), reverse a's [1, 2, 3] (heaviest 4); c taught none
    assert (scan.theta, reverse.theta) == (1.0, 4.0)
    assert [final_of(name, [r for r in out if r.instance == name]).objective for name in "abc"] == [7.0, 3.0, 6.0]

    scan, reverse = views()
    cotrain_round([scan, reverse], [a, b, c], 1, lambda v, inst: v.solve(inst), to="both")
    # both views are taught a's [1, 2, 3] (4), b's [3, 4, 5] (1) and the tied [0, 2, 4] of c (3)
    assert scan.theta == pytest.approx(8 / 3) and reverse.theta == pytest.approx(8 / 3)

    bad = toy.checked(a, "scan", [0, 0, 1], 3, 0, 0.0)  # an item twice: weight 11 if it counted
    good = toy.checked(a, "reverse", [0, 1, 4], 3, 0, 0.0)  # 5 + 1 + 9 = 15
    assert not bad.feasible and "repeats an item" in bad.extra["reason"]
    assert exchange({"scan": bad, "reverse": good}) == {"scan": good}
    assert final_of("a", [bad, good]).objective == 15.0


def test_register_family_refuses_a_name_in_use(toy):
    """register_family cannot replace a family (mvc, the control family) or another planner of a
    registered one; it refuses before it changes anything."""
    from copier_run import config, families

    before = (dict(config.ENV_SCHEMAS), dict(config.FAMILY_KEYS), dict(families.FAMILIES))
    for name in ("mvc", "control"):
        with pytest.raises(ValueError, match=f"env family '{name}' is already defined"):
            families.register_family(name, toy.ToyEnvConfig, toy.make_toy_plan)
    assert (config.ENV_SCHEMAS, config.FAMILY_KEYS, families.FAMILIES) == before


def test_toy_family_run_picks_the_better_view_per_instance(section4, toy):
    """Section 4's run through the CLI (run_toy.py): against values computed here from the instance
    files, independently of the family's code. Labels are each instance's best 3 items; round 0 sets
    both thetas to the labels' mean heaviest item; in each round, on every instance where one view's
    checked solution is strictly lighter it teaches the other, and a taught view's theta is the mean
    heaviest item of what it was taught (an untaught view keeps its theta); every objective is its
    solution file's weight; Final is the lighter view per test instance, and the gaps are to the
    best 3 items. Then a solution file edited to repeat an item makes the rerun refuse it (exit 1)."""
    folder = section4.folder
    data = folder / "data/toy/n8/instances_0"
    weights = {p.name.removesuffix(".items.json"): json.loads(p.read_text())
               for p in data.glob("*/*.items.json")}
    assert len(weights) == 4 + 4 + 4
    best = {name: float(sum(sorted(w)[:3])) for name, w in weights.items()}
    stem = folder / "results/runs/toy/n8_k3/copier/seed_0"
    header, rows = read_csv(stem.with_suffix(".csv"))
    assert header == ["round", "split", "instance", "method", "objective", "nodes", "seconds", "gap"]

    def solution(rnd: int, method: str, name: str) -> list[int]:
        d = json.loads((stem.with_suffix(".solutions") / f"round_{rnd}" / method / f"{name}.json").read_text())
        items = d["items"]
        assert len(set(items)) == 3 and all(0 <= i < 8 for i in items)
        return items

    def theta(rnd: int, view: str) -> float:
        return json.loads((stem.with_suffix(".models") / f"round_{rnd}" / f"{view}.pt").read_text())["theta"]

    labelled = [r for r in rows if r["round"] == "0"]
    assert [(r["split"], r["method"]) for r in labelled] == [("labelled", "label")] * 4
    assert all(float(r["objective"]) == best[r["instance"]] for r in labelled)
    heaviest = [sorted(weights[r["instance"]])[2] for r in labelled]  # the heaviest of the best 3 items
    assert theta(0, "scan") == theta(0, "reverse") == pytest.approx(sum(heaviest) / 4)

    exchanges = 0
    for rnd in (1, 2):
        batch = [r for r in rows if r["round"] == str(rnd)]
        names = sorted({r["instance"] for r in batch})
        assert len(names) == 2 and [r["method"] for r in batch] == ["scan", "reverse"] * 2
        taught = {"scan": [], "reverse": []}
        for name in names:
            obj = {}
            for r in (r for r in batch if r["instance"] == name):
                items = solution(rnd, r["method"], name)
                obj[r["method"]] = float(sum(weights[name][i] for i in items))
                assert float(r["objective"]) == obj[r["method"]]
            if obj["scan"] != obj["reverse"]:
                winner, loser = sorted(obj, key=obj.get)
                taught[loser].append(max(weights[name][i] for i in solution(rnd, winner, name)))
                exchanges += 1
        for view, demos in taught.items():
            want = sum(demos) / len(demos) if demos else theta(rnd - 1, view)
            assert theta(rnd, view) == pytest.approx(want), (rnd, view, demos)
    assert exchanges >= 2  # the run exercised the exchange (seed 0's instances)

    test = [r for r in rows if r["round"] == "3"]
    names = sorted({r["instance"] for r in test})
    assert len(names) == 4 and all(r["split"] == "test" for r in test)
    for name in names:
        per = {r["method"]: r for r in test if r["instance"] == name}
        assert list(per) == ["scan", "reverse", "final"]
        for view in ("scan", "reverse"):
            assert float(per[view]["objective"]) == sum(weights[name][i] for i in solution(3, view, name))
        assert float(per["final"]["objective"]) == min(float(per["scan"]["objective"]), float(per["reverse"]["objective"]))
        assert int(per["final"]["nodes"]) == 8 + 8  # both views read all 8 items
        for r in per.values():
            assert float(r["gap"]) == pytest.approx((float(r["objective"]) - best[name]) / best[name])

    before = stem.with_suffix(".csv").read_text()
    edited = stem.with_suffix(".solutions") / "round_3" / "scan" / f"{names[0]}.json"
    record = json.loads(edited.read_text())
    record["items"] = [record["items"][0]] * 3
    edited.write_text(json.dumps(record) + "\n")
    command = next(b for b in read_page()[0][4].blocks if b.lang == "console").text.split("\n")[0][2:]
    r = run_command(read_page()[0][4], folder, command)
    assert r.returncode == 1, r.describe()
    assert f"{edited.relative_to(folder)}: {names[0]}: {record['items']} repeats an item" in r.stderr, r.describe()
    assert "an invalid solution is never counted" in r.stderr and "Traceback" not in r.output
    assert stem.with_suffix(".csv").read_text() == before
