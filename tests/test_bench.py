"""The benchmark keeps working: a smoke run at a tiny step count writes a well-formed CSV.

No test asserts a time: only that every mode ran its steps and reported a rate.
"""

import importlib.util
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent


def load_bench():
    spec = importlib.util.spec_from_file_location("bench", ROOT / "scripts" / "bench.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_bench_smoke_writes_one_row_per_env_and_mode(tmp_path, capsys):
    bench = load_bench()
    out = tmp_path / "bench.csv"
    assert bench.main(["--steps", "4096", "--envs", "acrobot", "--out", str(out)]) == 0
    d = pd.read_csv(out)
    assert list(d.columns) == bench.COLUMNS
    assert list(d["mode"]) == ["raw", "sb3_ppo", "single", "copier"]
    assert (d["steps"] >= 4096).all()  # every mode trained on (at least) the same steps
    assert (d.loc[d["mode"].isin(["single", "copier"]), "steps"] == 4096).all()
    assert (d["steps_per_s"] > 0).all() and (d["peak_rss_mb"] > 0).all()
    assert (d.loc[d["mode"] == "copier", "eval_steps"] > 0).all()  # evaluation is counted apart
    printed = capsys.readouterr().out
    assert "copier/raw" in printed and "copier wall time: rollouts" in printed


def test_bench_rejects_too_few_steps(tmp_path, capsys):
    bench = load_bench()
    out = tmp_path / "bench.csv"
    assert bench.main(["--steps", "100", "--out", str(out)]) == 2
    assert "--steps=100" in capsys.readouterr().err
    assert not out.exists()


def test_markdown_table_gives_each_rate_relative_to_raw(tmp_path):
    bench = load_bench()
    csv_path = tmp_path / "bench.csv"
    csv_path.write_text(
        "env,mode,steps,seconds,steps_per_s,peak_rss_mb,eval_steps\n"
        "hopper,raw,100,1.0,100.0,10.0,0\nhopper,copier,100,2.0,50.0,12.0,7\n"
    )
    lines = bench.markdown(csv_path).splitlines()
    assert len(lines) == 4
    assert "| hopper | raw | 100 | 1.0 | 100.0 | 1.00 |" in lines[2]
    assert "| hopper | copier | 100 | 2.0 | 50.0 | 0.50 | 12.0 | 7 |" == lines[3]
