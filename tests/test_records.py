"""The long-format run CSV, crash-safe reading, truncation on resume, and config diffs."""

import math

import numpy as np
import pandas as pd
import pytest

from copier_run.records import (
    COLUMNS,
    CsvLog,
    RunPaths,
    diff_configs,
    last_iteration,
    read_rows,
    truncate,
    write_json,
)


def row(it, view="A", **kw):
    r = {
        "iteration": it, "view": view, "timesteps": 100 * it, "total_timesteps": 200 * it,
        "return_mean": float("nan"), "return_std": float("nan"), "stoch_return_mean": float("nan"),
        "stoch_return_std": float("nan"), "train_return_mean": -80.5 + it,
        "kl": 0.125, "aux_loss": 1.5e-3, "lam": 0.1, "teacher": "", "entropy": 0.69,
        "agreement": 0.75, "theorem2_bound": float("nan"), "wall_time_s": 1.25 * it,
    }
    r.update(kw)
    return r


def test_header_is_columns(tmp_path):
    p = tmp_path / "sub" / "seed_0.csv"
    CsvLog(p)
    assert p.read_text().splitlines() == [",".join(COLUMNS)]
    assert read_rows(p) == []
    assert last_iteration(p) == 0


def test_existing_log_is_not_rewritten(tmp_path):
    p = tmp_path / "seed_0.csv"
    CsvLog(p).append([row(1)])
    CsvLog(p)  # reopening (resume) keeps the rows
    assert [r["iteration"] for r in read_rows(p)] == ["1"]


def test_append_then_read_rows(tmp_path):
    p = tmp_path / "seed_0.csv"
    log = CsvLog(p)
    log.append([row(1, "A", return_mean=-90.0, teacher="B"), row(1, "B", return_mean=-85.25)])
    log.append([row(2, "A"), row(2, "B", teacher="A, with comma")])
    rows = read_rows(p)
    assert len(rows) == 4
    assert all(list(r) == COLUMNS for r in rows)
    assert [(r["iteration"], r["view"]) for r in rows] == [("1", "A"), ("1", "B"), ("2", "A"), ("2", "B")]
    assert float(rows[0]["return_mean"]) == -90.0 and rows[0]["teacher"] == "B"
    assert float(rows[1]["return_mean"]) == -85.25 and rows[1]["teacher"] == ""
    assert math.isnan(float(rows[2]["return_mean"]))
    assert rows[3]["teacher"] == "A, with comma"  # quoted properly
    assert float(rows[0]["aux_loss"]) == 1.5e-3  # floats round-trip exactly (repr)
    assert last_iteration(p) == 2


def test_append_missing_column_raises(tmp_path):
    p = tmp_path / "seed_0.csv"
    r = row(1)
    del r["kl"]
    with pytest.raises(KeyError):
        CsvLog(p).append([r])
    assert read_rows(p) == []  # nothing half-written


def test_unterminated_last_line_is_ignored(tmp_path):
    p = tmp_path / "seed_0.csv"
    CsvLog(p).append([row(1), row(2)])
    with open(p, "a") as f:
        f.write("3,A,300,600,nan,nan,-77.5,0.1")  # a crash mid-write
    rows = read_rows(p)
    assert [r["iteration"] for r in rows] == ["1", "2"]
    assert last_iteration(p) == 2


def test_truncate_keeps_rows_up_to_iteration(tmp_path):
    p = tmp_path / "seed_0.csv"
    log = CsvLog(p)
    for it in range(1, 6):
        log.append([row(it, "A"), row(it, "B")])
    with open(p, "a") as f:
        f.write("6,A,1")  # unterminated garbage from a crash
    truncate(p, 3)
    rows = read_rows(p)
    assert [(r["iteration"], r["view"]) for r in rows] == [(str(i), v) for i in (1, 2, 3) for v in "AB"]
    assert p.read_text().endswith("\n")
    assert p.read_text().splitlines()[0] == ",".join(COLUMNS)
    assert not (tmp_path / "seed_0.csv.tmp").exists()
    # appending after truncation continues cleanly
    CsvLog(p).append([row(4, "A")])
    assert [r["iteration"] for r in read_rows(p)] == ["1", "1", "2", "2", "3", "3", "4"]
    truncate(p, 0)
    assert read_rows(p) == [] and p.read_text() == ",".join(COLUMNS) + "\n"


def test_diff_configs_names_nested_keys():
    old = {"seed": 0, "lam": 0.1, "learner": {"n_steps": 256, "net_arch": [64, 32], "opt": {"lr": 0.01}},
           "env": {"id": "Acrobot-v1", "kwargs": {}}, "gone": 1}
    new = {"seed": 0, "lam": 0.2, "learner": {"n_steps": 256, "net_arch": [64, 64], "opt": {"lr": 0.02}},
           "env": {"id": "Acrobot-v1", "kwargs": {}}, "added": True}
    assert diff_configs(old, new) == [
        "added (None -> True)",
        "gone (1 -> None)",
        "lam (0.1 -> 0.2)",
        "learner.net_arch ([64, 32] -> [64, 64])",
        "learner.opt.lr (0.01 -> 0.02)",
    ]
    assert diff_configs(old, old) == []
    assert diff_configs({"a": {"b": 1}}, {"a": 5}) == ["a ({'b': 1} -> 5)"]


def test_pandas_reads_the_csv_with_the_right_dtypes(tmp_path):
    p = tmp_path / "seed_0.csv"
    log = CsvLog(p)
    log.append([row(1, "A", return_mean=-90.0, teacher="B"), row(1, "B", return_mean=-80.0)])
    log.append([row(2, "A", theorem2_bound=0.4), row(2, "B")])
    df = pd.read_csv(p)
    assert list(df.columns) == COLUMNS
    for c in ("iteration", "timesteps", "total_timesteps"):
        assert df[c].dtype == np.int64, c
    for c in ("return_mean", "return_std", "stoch_return_mean", "stoch_return_std", "train_return_mean", "kl", "aux_loss", "lam", "entropy",
              "agreement", "theorem2_bound", "wall_time_s"):
        assert df[c].dtype == np.float64, c
    assert df["view"].tolist() == ["A", "B", "A", "B"]
    assert df["return_mean"].isna().tolist() == [False, False, True, True]
    assert df["teacher"].fillna("").tolist() == ["B", "", "", ""]
    assert df.loc[2, "theorem2_bound"] == 0.4


def test_numpy_scalars_are_written_as_numbers(tmp_path):
    p = tmp_path / "seed_0.csv"
    CsvLog(p).append([row(1, kl=np.float64(0.5), return_mean=np.float32(2.5), wall_time_s=np.float64(3.0))])
    df = pd.read_csv(p)
    assert df["kl"].dtype == np.float64 and df.loc[0, "kl"] == 0.5
    assert df.loc[0, "wall_time_s"] == 3.0


def test_run_paths_layout(tmp_path):
    paths = RunPaths.at(str(tmp_path), "acrobot", "first_second", "copier", 3)
    base = tmp_path / "acrobot" / "first_second" / "copier"
    assert paths.csv == base / "seed_3.csv"
    assert paths.config == base / "seed_3.yaml"
    assert paths.meta == base / "seed_3.json"
    assert paths.ckpt == base / "seed_3.ckpt"


def test_write_json_is_sorted_and_complete(tmp_path):
    p = tmp_path / "m.json"
    write_json(p, {"b": 1, "a": [1, 2]})
    assert p.read_text() == '{\n  "a": [\n    1,\n    2\n  ],\n  "b": 1\n}\n'


# ------------------------------------------------------------ check_csv: what a resume may trust


def write_csv(tmp_path, rows, tail=""):
    """A run CSV with the given rows (via CsvLog) and ``tail`` appended raw (damage)."""
    p = tmp_path / "seed_0.csv"
    log = CsvLog(p)
    if rows:
        log.append(rows)
    if tail:
        with open(p, "a", encoding="utf-8") as f:
            f.write(tail)
    return p


def rows_for(iterations, views=("A", "B")):
    return [row(it, v) for it in iterations for v in views]


def test_check_csv_whole_file(tmp_path):
    from copier_run.records import check_csv

    p = write_csv(tmp_path, rows_for([1, 2, 3]))
    c = check_csv(p, ["A", "B"])
    assert (c.good, c.problem) == (3, None)
    (tmp_path / "empty").mkdir()
    c = check_csv(write_csv(tmp_path / "empty", []), ["A", "B"])
    assert (c.good, c.problem) == (0, None)


@pytest.mark.parametrize(
    "rows,tail,good,words",
    [
        # a kill mid-write: the last line has no newline
        (rows_for([1, 2]), "3,A,300,600,nan", 2, "half-written"),
        # iteration 3 has only view A
        (rows_for([1, 2]) + [row(3, "A")], "", 2, "no row for view B"),
        # iteration 2's rows twice
        (rows_for([1, 2, 2, 3]), "", 2, "duplicate"),
        # iteration 2 missing entirely
        (rows_for([1, 3]), "", 1, "out of order"),
        # a line cut short in the middle of the file
        (rows_for([1]), "2,A,200\n2,B," + ",".join(["1"] * 15) + "\n", 1, "3 of 17 columns"),
        # a number column holding text
        (rows_for([1]) + [row(2, "A", kl="oops"), row(2, "B")], "", 1, "not a number"),
    ],
)
def test_check_csv_finds_damage_and_trusts_the_prefix(tmp_path, rows, tail, good, words):
    from copier_run.records import check_csv

    c = check_csv(write_csv(tmp_path, rows, tail), ["A", "B"])
    assert c.good == good
    assert c.problem is not None and words in c.problem, c.problem


def test_check_csv_bad_header_and_missing_file(tmp_path):
    from copier_run.records import check_csv

    p = tmp_path / "seed_0.csv"
    assert check_csv(p, ["A"]).problem == "the file is missing"
    p.write_text("iteration,view\n1,A\n")
    c = check_csv(p, ["A"])
    assert c.good == 0 and "header" in c.problem


def test_truncate_drops_a_damaged_tail_whole(tmp_path):
    p = write_csv(tmp_path, rows_for([1, 2, 3]), "4,A,1,2")
    truncate(p, 2)
    got = read_rows(p)
    assert [(int(r["iteration"]), r["view"]) for r in got] == [(1, "A"), (1, "B"), (2, "A"), (2, "B")]
    assert p.read_text().endswith("\n")


def test_truncate_with_rows_per_iteration_drops_duplicates_of_the_last_kept_iteration(tmp_path):
    p = write_csv(tmp_path, rows_for([1, 2, 2]))  # iteration 2's rows written twice
    truncate(p, 2, rows_per_iteration=2)
    assert [(int(r["iteration"]), r["view"]) for r in read_rows(p)] == [(1, "A"), (1, "B"), (2, "A"), (2, "B")]


ZEN5_CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 26
model\t\t: 2
flags\t\t: fpu sse2 avx avx2 fma avx512f avx512dq avx512bw avx512vl
processor\t: 1
vendor_id\t: GenuineIntel
cpu family\t: 6
"""


def test_numerics_id_names_vendor_isa_family_and_model(tmp_path):
    import platform

    from copier_run.records import numerics_id

    (tmp_path / "zen5").write_text(ZEN5_CPUINFO)
    # the first processor's block, read by hand from the text above
    assert numerics_id(tmp_path / "zen5") == f"{platform.machine()}-AuthenticAMD-avx512-family26-model2"
    assert numerics_id(tmp_path / "zen5", detail=False) == f"{platform.machine()}-AuthenticAMD-avx512"
    (tmp_path / "avx2").write_text("vendor_id : GenuineIntel\ncpu family : 6\nmodel : 85\nflags : avx avx2 fma avx512f\n")
    assert numerics_id(tmp_path / "avx2") == f"{platform.machine()}-GenuineIntel-avx2-family6-model85"
    assert numerics_id(tmp_path / "absent") == f"{platform.machine()}-unknown-baseline"


def test_reruns_prefer_the_full_kind_then_the_kind_without_family_and_model(tmp_path, monkeypatch):
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).parent))  # tests/reruns.py, without leaving sys.path changed
    import reruns

    from copier_run import records

    monkeypatch.setattr(reruns, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(reruns, "RERUNS", tmp_path / "results" / "reruns")
    monkeypatch.setattr(records, "numerics_id", lambda detail=True: "k-v-avx512-family26-model2" if detail else "k-v-avx512")
    stem = tmp_path / "results" / "control" / "run" / "seed_0"
    full = tmp_path / "results/reruns/k-v-avx512-family26-model2/control/run/seed_0.csv"
    coarse = tmp_path / "results/reruns/k-v-avx512/control/run/seed_0.csv"
    committed = pd.DataFrame({"map": ["a", "b"], "objective": [1.0, 2.0]})
    assert reruns.reference_path(stem) == full and not full.exists()
    assert reruns.expected(stem, committed, ["map"]).equals(committed)
    coarse.parent.mkdir(parents=True)
    pd.DataFrame({"map": ["b"], "objective": [2.5]}).to_csv(coarse, index=False)
    assert reruns.reference_path(stem) == coarse
    assert reruns.expected(stem, committed, ["map"])["objective"].tolist() == [1.0, 2.5]
    reruns.record(stem, pd.DataFrame({"map": ["a"], "objective": [0.5]}), ["map"])  # always under the full id
    assert full.exists() and pd.read_csv(coarse)["objective"].tolist() == [2.5]
    assert reruns.reference_path(stem) == full
    assert reruns.expected(stem, committed, ["map"])["objective"].tolist() == [0.5, 2.0]
