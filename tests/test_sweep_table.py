"""scripts/sweep_table.py: the held-out sweeps' table and the setting each rule chooses.

Synthetic sweep folders (the runner's writer, CsvLog, and a matching .json and .yaml) with final
returns given by hand; the rule's choice, its tie-break and the refusal of incomplete sweeps are
checked against those numbers."""

from __future__ import annotations

import statistics
from pathlib import Path

import pandas as pd
import pytest
import yaml

from copier_run.records import CsvLog, write_json
from test_control_tables import load_script

SEEDS = [100, 101, 102]
SPLIT = {"acrobot": "first_second", "swimmer": "odd_even", "hopper": "odd_even"}


def write(root: Path, env: str, method: str, seed: int, finals: dict, cfg: dict) -> None:
    """A complete 2-iteration run whose last row of view v has return_mean finals[v]."""
    stem = root / env / SPLIT[env] / method / f"seed_{seed}"
    log = CsvLog(stem.with_suffix(".csv"))
    for it in (1, 2):
        log.append([{
            "iteration": it, "view": v, "timesteps": 10 * it, "total_timesteps": 20 * it,
            "return_mean": finals[v] if it == 2 else float("nan"), "return_std": 0.0 if it == 2 else float("nan"),
            "stoch_return_mean": finals[v] - 1 if it == 2 else float("nan"), "stoch_return_std": 0.0 if it == 2 else float("nan"),
            "train_return_mean": 0.0, "kl": 0.5 if v == "A" else 1.5, "aux_loss": 0.1, "lam": 0.0, "teacher": "",
            "entropy": 0.5, "agreement": float("nan"), "theorem2_bound": float("nan"), "wall_time_s": 1.0,
        } for v in ("A", "B")])
    write_json(stem.with_suffix(".json"), {"status": "complete", "iterations": 2})
    stem.with_suffix(".yaml").write_text(yaml.safe_dump(cfg))


#: lam -> per seed (A, B) final returns; scores (mean over seeds and views) by hand below
ACROBOT = {0.003: [(-80, -90), (-85, -95), (-500, -80)],   # (-170 - 180 - 580) / 6 = -155
           0.01: [(-80, -80), (-82, -84), (-84, -86)],     # -496 / 6 = -82.667: the best
           0.1: [(-81, -83), (-85, -83), (-86, -78)]}      # -496 / 6 = -82.667: a tie, the larger lam
SWIMMER = {(0.99, 256, 8): [(20, 30), (25, 35), (22, 28)],          # 160 / 6 = 26.667
           (0.9999, 1000, 2): [(100, 300), (50, 350), (90, 310)]}   # 1200 / 6 = 200: the best


@pytest.fixture
def sweeps(tmp_path) -> Path:
    root = tmp_path / "sweeps"
    for (gamma, n_steps, n_envs), per_seed in SWIMMER.items():
        folder = root / "swimmer" / f"gamma{gamma}_{n_steps}x{n_envs}"
        for s, (a, b) in zip(SEEDS, per_seed):
            write(folder, "swimmer", "single", s, {"A": a, "B": b},
                  {"env": {"learner": {"gamma": gamma, "n_steps": n_steps, "n_envs": n_envs}}, "lam": 0.01})
    for env in SPLIT:
        for lam, per_seed in ACROBOT.items():  # every env gets the same numbers
            for s, (a, b) in zip(SEEDS, per_seed):
                write(root / "lam" / f"lam{lam}", env, "copier", s, {"A": a, "B": b}, {"lam": lam})
        for s in SEEDS:
            write(root / "lam" / "single", env, "single", s, {"A": -90, "B": -200}, {"lam": 0.1})
    return root


def test_rules_choose_by_the_mean_over_seeds_and_views(sweeps, tmp_path):
    mod = load_script("sweep_table")
    out = tmp_path / "out"
    assert mod.main(["--results", str(sweeps), "--out", str(out)]) == 0
    d = pd.read_csv(out / "sweep.csv")
    swim = d[d["sweep"] == "swimmer_learner"]
    assert set(swim[swim["chosen"]]["setting"]) == {"gamma=0.9999, 1000 x 2"}
    assert swim[swim["setting"] == "gamma=0.9999, 1000 x 2"]["score"].iloc[0] == pytest.approx(200.0)
    assert swim[swim["setting"] == "gamma=0.99, 256 x 8"]["score"].iloc[0] == pytest.approx(160 / 6)
    for env in SPLIT:
        lam = d[(d["sweep"] == "lam") & (d["env"] == env)]
        scores = {s: lam[lam["setting"] == s]["score"].iloc[0] for s in lam["setting"].unique()}
        assert scores["lam=0.003"] == pytest.approx(-930 / 6)
        assert scores["lam=0.01"] == pytest.approx(-496 / 6) == scores["lam=0.1"]
        assert set(lam[lam["chosen"]]["setting"]) == {"lam=0.01"}  # the tie goes to the smaller lam
        a = lam[(lam["setting"] == "lam=0.003") & (lam["view"] == "A")].iloc[0]
        assert a["mean"] == pytest.approx(statistics.mean([-80, -85, -500]))
        assert a["std"] == pytest.approx(statistics.stdev([-80, -85, -500]))
        assert a["kl"] == pytest.approx(0.5) and a["n"] == 3
        ref = lam[lam["setting"] == "single-view PG (reference)"]
        assert len(ref) == 2 and not ref["chosen"].any() and ref["kl"].isna().all()
    md = (out / "sweep.md").read_text(encoding="utf-8")
    assert "| gamma=0.9999, 1000 x 2 | 80.0 ± 26.5 | 320.0 ± 26.5 | 200.0 | **chosen** |" in md
    assert "| Hopper | lam=0.01 | -82.0 ± 2.0 | -83.3 ± 3.1 | -82.7 | 1 | **chosen** |" in md


def test_an_incomplete_sweep_is_refused(sweeps, tmp_path, capsys):
    mod = load_script("sweep_table")
    (sweeps / "lam" / "lam0.01" / "hopper" / "odd_even" / "copier" / "seed_101.csv").unlink()
    out = tmp_path / "out"
    assert mod.main(["--results", str(sweeps), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "missing:" in err and "lam0.01/hopper/odd_even/copier/seed_101.csv" in err
    assert not out.exists()
