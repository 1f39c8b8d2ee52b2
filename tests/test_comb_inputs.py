"""The combinatorial families' inputs: settings they would silently ignore are refused, and a damaged
graph, label, map or manifest in their cache is one line naming the file (exit 1), with nothing written.

Each command line runs through the console script's entry point (``run_entry``: the same code path as
the installed script, in this process); a damaged cache also as a real process, beside a tiny real
run whose record is read. Instance sets are one
labelled and one test instance, generated here without solving anything: the refusals come from the
plan, before any solve.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from copier_run.combinatorial import instances as ins
from copier_run.combinatorial import mvc
from copier_run.combinatorial import path as P
from test_cli import Result, assert_wrote_nothing, ok, run_cli, run_entry, run_many, snapshot

ONE_EACH = "env.sizes={labelled: 1, unlabelled: 0, validation: 0, test: 1}"


def mvc_args(data: Path, method: str = "approx") -> list[str]:
    return ["env=mvc", "env.scale=20-40", ONE_EACH, f"method={method}", f"env.data_dir={data}", "quiet=true"]


def path_args(data: Path) -> list[str]:
    return ["env=path_planning", "env.maps=smoke", "env.waypoints=8", ONE_EACH, "method=scip",
            f"env.data_dir={data}", "quiet=true"]


def mvc_set(tmp_path: Path) -> tuple[Path, Path]:
    """(env.data_dir, the instance folder) of a 1 + 1 graph set at the 20-40 scale."""
    data = tmp_path / "data"
    mvc.make_mvc_instances(data / "20-40" / "instances_0", "20-40", 0, ins.SplitSizes(1, 0, 0, 1))
    return data, data / "20-40" / "instances_0"


def path_set(tmp_path: Path) -> tuple[Path, Path]:
    data = tmp_path / "data"
    P.make_path_instances(data / "smoke" / "instances_0", "smoke", 0, ins.SplitSizes(1, 0, 0, 1),
                          P.PlanSpec(waypoints=8))  # experiment=path_smoke's planning model
    return data, data / "smoke" / "instances_0"


def assert_one_line(r: Result, code: int, *parts: str) -> str:
    """Exit `code`, no traceback, one stderr line holding every part; returns the line."""
    assert r.returncode == code, r.describe()
    assert "Traceback" not in r.output, r.describe()
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("copier-run: error: "), r.describe()
    for part in parts:
        assert part in lines[0], f"{part!r} not in {lines[0]!r}"
    return lines[0]


# ------------------------------------------------------------------------ settings that did nothing


@pytest.mark.parametrize("args", [
    ["env=mvc", "exchange=none", "method=copier"],
    ["env=mvc", "exchange=trajectory"],
    ["env=mvc", "exchange=interactive"],  # the default's own value: chosen, so refused all the same
    ["env=path_planning", "exchange=none"],
    ["env=path_planning", "exchange.mode=trajectory"],
], ids=lambda a: " ".join(a))
def test_an_exchange_mode_is_refused_with_what_to_use(tmp_path, capsys, monkeypatch, args):
    # The combinatorial code never reads exchange.mode: method=copier co-trained whatever it said.
    r = run_entry(tmp_path / "cwd", [*args, f"env.data_dir={tmp_path / 'data'}"], capsys, monkeypatch)
    given = args[1]
    line = assert_one_line(r, 2, given, "method=single", "exchange.to=worse|both")
    assert line.removeprefix("copier-run: error: ").startswith(given)
    assert_wrote_nothing(r)


def test_the_default_exchange_still_composes_for_the_combinatorial_families(tmp_path):
    # configs/config.yaml selects exchange: interactive; only a choice on the command line is refused
    from copier_run.cli import CONFIGS
    from copier_run.precheck import check_command_line

    for args in (["env=mvc"], ["env=path_planning"], ["env=mvc", "exchange.to=both"]):
        assert check_command_line(CONFIGS, [*args, f"env.data_dir={tmp_path}", f"results_dir={tmp_path}"]) is None


@pytest.mark.parametrize("key,value,shown", [
    ("eps_start", "2", "2"),  # epsilon is a probability
    ("eps_end", "1.5", "1.5"),
    ("learning_rate", "2", "2"),  # an Adam step above 1 is a typo
    ("round_bc_steps", "-1", "-1"),  # a count of cloning steps
])
def test_graph_learner_values_out_of_range_are_refused(tmp_path, capsys, monkeypatch, key, value, shown):
    args = ["env=mvc", f"graph_learner.{key}={value}", f"env.data_dir={tmp_path / 'data'}"]
    r = run_entry(tmp_path / "cwd", args, capsys, monkeypatch)
    line = assert_one_line(r, 2, f"graph_learner.{key}={shown}")
    assert "must lie in" in line
    assert_wrote_nothing(r)


@pytest.mark.parametrize("env", ["mvc", "path_planning"])
def test_lam_is_refused_where_nothing_reads_it(tmp_path, capsys, monkeypatch, env):
    # MVC weighs its demonstrations by graph_learner.demo_c, path planning has no weight at all
    r = run_entry(tmp_path / "cwd", [f"env={env}", "lam=0.5", f"env.data_dir={tmp_path / 'data'}"], capsys, monkeypatch)
    assert_one_line(r, 2, "lam=0.5", f"does not apply to env={env}")
    assert_wrote_nothing(r)


def test_the_edge_probability_the_generator_ignores_is_refused(tmp_path, capsys, monkeypatch):
    r = run_entry(tmp_path / "cwd", ["env=mvc", "env.edge_p=0.3", f"env.data_dir={tmp_path / 'data'}"],
                  capsys, monkeypatch)
    assert_one_line(r, 2, "env.edge_p=0.3", "0.15")
    assert_wrote_nothing(r)


@pytest.mark.parametrize("scale, budget", [("100-200", 100), ("200-300", 200), ("300-400", 300), ("400-500", 400)])
def test_a_scale_run_alone_gets_the_original_codes_node_budget(scale, budget):
    """The original code (cotrain-withRL.sh) gives the four scales 100, 200, 300 and 400 nodes; an explicit
    env.node_budget still wins."""
    from hydra import compose, initialize_config_dir

    from copier_run.cli import CONFIGS

    with initialize_config_dir(CONFIGS, version_base="1.3"):
        for extra in ([], ["experiment=mvc_figure5"]):
            cfg = compose("config", overrides=["env=mvc", f"env.scale={scale}", *extra])
            assert cfg.env.node_budget == budget
        cfg = compose("config", overrides=["env=mvc", f"env.scale={scale}", "env.node_budget=7"])
        assert cfg.env.node_budget == 7


@pytest.mark.parametrize("scale", ["100-200", "200-300", "300-400", "400-500"])
def test_figure5_labels_each_scale_by_its_own_rule(scale):
    """100-200 keeps the settings its committed labels were made with (read from the label files);
    the larger scales, whose 10 / 20 s labels lost to pruned greedy, get at least 60 / 120 CPU s and a
    rule that can never lose to it; an explicit value still wins."""
    from hydra import compose, initialize_config_dir

    from copier_run.cli import CONFIGS

    with initialize_config_dir(CONFIGS, version_base="1.3"):
        env = compose("config", overrides=["env=mvc", "experiment=mvc_figure5", f"env.scale={scale}"]).env
        if scale == "100-200":
            root = Path(__file__).resolve().parent.parent / "results/mvc/100-200/instances_0"
            made = {split: {(json.loads(f.read_text())["time_limit"], json.loads(f.read_text()).get("start", "none"))
                            for f in (root / split).glob("*.label.json")} for split in ("labelled", "test")}
            assert made["labelled"] == {(env.label_time_limit, env.label_start.value)}
            assert made["test"] == {(env.best_time_limit, env.label_start.value)}
        else:
            assert env.label_time_limit >= 60 and env.best_time_limit >= 120
            assert env.label_start.value in ("best_of", "pruned_greedy")
        again = compose("config", overrides=["env=mvc", "experiment=mvc_figure5", f"env.scale={scale}",
                                             "env.label_time_limit=7", "env.label_start=none"]).env
        assert again.label_time_limit == 7 and again.label_start.value == "none"


def test_a_scale_without_a_budget_is_one_line(tmp_path, capsys, monkeypatch):
    r = run_entry(tmp_path / "cwd", ["env=mvc", "env.scale=50-60", f"env.data_dir={tmp_path / 'data'}"],
                  capsys, monkeypatch)
    line = assert_one_line(r, 2, "env.scale=50-60", "100-200")
    assert line.removeprefix("copier-run: error: ").startswith("env.scale=50-60: "), line
    assert_wrote_nothing(r)


@pytest.fixture(scope="module")
def processes(tmp_path_factory) -> dict[str, Result]:
    """Two real processes at once: a tiny MVC run (1 + 1 graphs, the 2-approximation), and a run on a
    damaged graph cache (the exit status and the single line as the installed script gives them)."""
    base = tmp_path_factory.mktemp("processes")
    data, _ = mvc_set(base / "run")
    bad, root = mvc_set(base / "damaged")
    with open(root / "test" / "test_000.edgelist", "a") as f:
        f.write("1 x\n")
    return run_many({"run": (base / "run" / "cwd", [*mvc_args(data), "graph_learner.bc_steps=7"]),
                     "damaged": (base / "damaged" / "cwd", mvc_args(bad))})


def test_bc_steps_is_the_name_and_an_mvc_record_has_no_lam(processes):
    r = ok(processes["run"])
    saved = yaml.safe_load((r.res / "mvc" / "20-40" / "approx" / "seed_0.yaml").read_text())
    assert saved["graph_learner"]["bc_steps"] == 7 and "bc_epochs" not in saved["graph_learner"]
    assert "lam" not in saved and "lam" not in saved["env"]


def test_a_damaged_cache_as_a_real_process(processes):
    r = processes["damaged"]
    assert_damaged(r, Path(r.cwd).parent / "data" / "20-40" / "instances_0" / "test" / "test_000.edgelist")


def test_bc_epochs_is_no_longer_a_key(tmp_path, capsys, monkeypatch):
    r = run_entry(tmp_path / "cwd", [*mvc_args(tmp_path / "data"), "graph_learner.bc_epochs=7"], capsys, monkeypatch)
    assert_one_line(r, 2, "graph_learner.bc_epochs=7", "no such key")
    assert_wrote_nothing(r)


# --------------------------------------------------------------------------------- damaged caches


def assert_damaged(r: Result, path: Path, then: str = "regenerated") -> None:
    assert_one_line(r, 1, str(path), f"delete it so it is {then}")
    assert_wrote_nothing(r)


def refused(tmp_path, capsys, monkeypatch, args, data: Path) -> Result:
    """Run, and check that the cache itself was left as it was."""
    before = snapshot(data)
    r = run_entry(tmp_path / "cwd", args, capsys, monkeypatch)
    assert snapshot(data) == before
    return r


def test_an_edgelist_line_that_is_not_two_integers(tmp_path, capsys, monkeypatch):
    data, root = mvc_set(tmp_path)
    g = root / "test" / "test_000.edgelist"
    with open(g, "a") as f:
        f.write("a b\n")
    r = refused(tmp_path, capsys, monkeypatch, mvc_args(data), data)
    assert_damaged(r, g)
    assert "'a b'" in r.stderr


def test_an_empty_edgelist(tmp_path, capsys, monkeypatch):
    data, root = mvc_set(tmp_path)
    g = root / "labelled" / "labelled_000.edgelist"
    g.write_text("")
    assert_damaged(refused(tmp_path, capsys, monkeypatch, mvc_args(data), data), g)


def test_an_edge_to_a_vertex_the_graph_does_not_have(tmp_path, capsys, monkeypatch):
    data, root = mvc_set(tmp_path)
    g = root / "test" / "test_000.edgelist"
    # the generator's contract (mvc.py): n is drawn first, uniform in [20, 40], from the instance's
    # own seed, so the vertices are 0 .. n-1 and vertex n is one past the last
    n = int(np.random.default_rng(ins.instance_seed(0, "test", 0)).integers(20, 41))
    with open(g, "a") as f:
        f.write(f"0 {n}\n")
    r = refused(tmp_path, capsys, monkeypatch, mvc_args(data), data)
    assert_damaged(r, g)
    assert f"{n} vertices" in r.stderr


def _label(graph: Path, **edit) -> Path:
    """A label beside `graph` as label_graphs writes it, its cover the 2-approximation (a cover)."""
    edges = [tuple(map(int, line.split())) for line in graph.read_text().splitlines()]
    cover = set()
    for u, v in edges:  # greedy maximal matching, both ends: covers every edge
        if u not in cover and v not in cover:
            cover |= {u, v}
    name = graph.name.removesuffix(".edgelist")
    record = {"graph": name, "cover": sorted(cover), "objective": len(cover), "gap": None, "seconds": 0.0,
              "status": "timelimit", "nodes": 1, "time_limit": 120.0, **edit}
    path = graph.with_name(name + ".label.json")
    path.write_text(json.dumps(record) + "\n")
    return path


def test_a_label_whose_objective_was_edited(tmp_path, capsys, monkeypatch):
    data, root = mvc_set(tmp_path)
    g = root / "test" / "test_000.edgelist"
    n = json.loads(_label(g).read_text())["objective"]
    label = _label(g, objective=n - 3)  # the cover still checks: only its size is misstated
    r = refused(tmp_path, capsys, monkeypatch, mvc_args(data), data)
    assert_damaged(r, label, "labelled again")
    assert f"objective {n - 3}" in r.stderr


def test_a_label_whose_cover_misses_an_edge(tmp_path, capsys, monkeypatch):
    data, root = mvc_set(tmp_path)
    g = root / "labelled" / "labelled_000.edgelist"
    cover = json.loads(_label(g).read_text())["cover"]
    u, v = map(int, g.read_text().split()[:2])  # the first edge: with both ends gone it is uncovered
    rest = [w for w in cover if w not in (u, v)]
    label = _label(g, cover=rest, objective=len(rest))
    r = refused(tmp_path, capsys, monkeypatch, mvc_args(data), data)
    assert_damaged(r, label, "labelled again")
    assert "is not covered" in r.stderr


def test_a_manifest_that_is_not_json(tmp_path, capsys, monkeypatch):
    data, root = mvc_set(tmp_path)
    (root / "instances.json").write_text("{{{")
    assert_damaged(refused(tmp_path, capsys, monkeypatch, mvc_args(data), data), root / "instances.json")


def test_a_cache_made_with_other_sizes_is_one_line(tmp_path, capsys, monkeypatch):
    data, root = mvc_set(tmp_path)
    args = [a if a != ONE_EACH else "env.sizes={labelled: 1, unlabelled: 0, validation: 0, test: 2}"
            for a in mvc_args(data)]
    r = refused(tmp_path, capsys, monkeypatch, args, data)
    line = assert_one_line(r, 2, "env.data_dir=", str(root / "instances.json"), "sizes")
    assert line.removeprefix("copier-run: error: ").startswith("env.data_dir=")
    assert_wrote_nothing(r)


def test_a_map_that_is_not_json(tmp_path, capsys, monkeypatch):
    data, root = path_set(tmp_path)
    m = root / "test" / "test_000.json"
    m.write_text("nope\n")
    assert_damaged(refused(tmp_path, capsys, monkeypatch, path_args(data), data), m)


def test_an_empty_map(tmp_path, capsys, monkeypatch):
    data, root = path_set(tmp_path)
    m = root / "labelled" / "labelled_000.json"
    m.write_text("")
    assert_damaged(refused(tmp_path, capsys, monkeypatch, path_args(data), data), m)


@pytest.mark.parametrize("damage", ["three corners", "a corner that is not a number"])
def test_a_map_with_a_malformed_obstacle(tmp_path, capsys, monkeypatch, damage):
    data, root = path_set(tmp_path)
    m = root / "test" / "test_000.json"
    d = json.loads(m.read_text())
    if damage == "three corners":
        d["obstacles"][0] = d["obstacles"][0][:3]
    else:
        d["obstacles"][0][2] = [0.5, "x"]
    m.write_text(json.dumps(d))
    r = refused(tmp_path, capsys, monkeypatch, path_args(data), data)
    assert_damaged(r, m)
    assert "obstacle 0" in r.stderr


def test_a_path_label_that_is_not_json(tmp_path, capsys, monkeypatch):
    data, root = path_set(tmp_path)
    folder = root / "labels_n8_d50_s0.0001_risk0.005_mtight"  # the planning model's label folder (path_run)
    folder.mkdir()
    label = folder / "test_000.label.json"
    label.write_text("{")
    assert_damaged(refused(tmp_path, capsys, monkeypatch, path_args(data), data), label, "labelled again")
