"""Features of the CLI that the other tests leave alone, end to end through ``copier-run``.

lam_schedule=linear, greedy and sampled evaluation, torch_threads=2, a finite Theorem 2 bound with a
small diagnostics.policy_bits, the metadata JSON, wall time across a kill -9 and resume,
scripts/summarize.py, ``--cfg job``, Swimmer, and env=gym. Independent runs are launched two at a
time (run_many); every budget is tiny.
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import copier_run
from test_cli import TINY, assert_complete, cli, child_env, ok, read_rows, run_base, run_cli, run_killed_at, run_many, without_wall

ROOT = Path(__file__).resolve().parent.parent
ITERS = 4096 // 2 // 256  # TINY, copier: 8 iterations of 64 x 4 steps per view

#: lam 1 -> 0 linearly over the 8 iterations, evaluated only at the end
LINEAR = [*TINY, "eval_every=100", "eval_episodes=1", "lam=1", "lam_schedule=linear", "lam_final=0", "checkpoint_every=3"]

#: CartPole-v1 (k = 2 actions) with two views of the full state and lam = 1: the views agree on
#: about 98% of their states by the last of the 10 iterations (2048 steps each; measured), and a
#: balancing policy uses both actions, so every N(a^B = i) is large. (On Acrobot the bound stays
#: NaN: trained policies almost never pick action 1, no torque, so N(a^B = 1) is 0 to 4 of 2048.)
CARTPOLE = ["env=gym", "env.id=CartPole-v1", "views=full", "total_timesteps=40960", "lam=1", "eval_episodes=2",
            "eval_every=5", "quiet=true"]
CP_ITERS = 40960 // 2 // 2048
CP_BATCH = 2048  # learner.n_steps x learner.n_envs = 256 x 8: the states each bound is computed on

#: Swimmer's env.learner: n_steps 256 x n_envs 8 = 2048 per view; 8192 -> 2 iterations per view
SWIMMER = ["env=swimmer", "total_timesteps=8192", "eval_episodes=1", "eval_every=100", "quiet=true"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("features")
    jobs = {
        "linear": (base / "linear", LINEAR),
        "threads2": (base / "threads2", [*LINEAR, "torch_threads=2"]),
        # two seeds in one results_dir (for summarize.py), both with |pi| = 1 bit
        "cp": (base / "cp", [*CARTPOLE, "diagnostics.policy_bits=1"]),
        "cp_seed1": (base / "cp", [*CARTPOLE, "diagnostics.policy_bits=1", "seed=1"]),
        # the default |pi| (32 bits per parameter), twice, and once evaluated only at the end
        "stoch": (base / "stoch", CARTPOLE),
        "stoch2": (base / "stoch2", CARTPOLE),
        "rare_eval": (base / "rare_eval", [*CARTPOLE, "eval_every=100"]),
        "swimmer": (base / "swimmer", SWIMMER),
    }
    return run_many(jobs)


def cp_stem(r, seed=0):
    return ok(r).res / "CartPole-v1" / "full" / "copier" / f"seed_{seed}"


def cp_rows(r, seed=0):
    return read_rows(cp_stem(r, seed).with_suffix(".csv"))


def nan(v) -> bool:
    return math.isnan(float(v))


EVAL_COLS = ("return_mean", "return_std")


def drop(rows, cols):
    return [{k: v for k, v in r.items() if k not in cols and k != "wall_time_s"} for r in rows]


# ---------------------------------------------------------------------------------- lam schedule


def test_linear_lam_schedule(runs):
    rows = read_rows(run_base(ok(runs["linear"]).res, "acrobot", "copier").with_suffix(".csv"))
    assert_complete(rows, ["A", "B"], ITERS)
    # lam_t = lam + (lam_final - lam) (t - 1) / (n - 1) = 1 - (t - 1) / 7 for t = 1..8:
    # 1, 6/7, 5/7, 4/7, 3/7, 2/7, 1/7, 0
    expected = {t: (8 - t) / 7 for t in range(1, ITERS + 1)}
    assert expected[1] == 1.0 and expected[ITERS] == 0.0
    for row in rows:
        assert float(row["lam"]) == pytest.approx(expected[int(row["iteration"])], abs=1e-12), row


def test_torch_threads_2_gives_the_same_rows(runs):
    # The policies are (64, 32) MLPs on batches of 256 states: far below the size at which torch
    # splits a matmul or reduction over threads, so the arithmetic (and every row) is unchanged.
    one = read_rows(run_base(ok(runs["linear"]).res, "acrobot", "copier").with_suffix(".csv"))
    two = read_rows(run_base(ok(runs["threads2"]).res, "acrobot", "copier").with_suffix(".csv"))
    assert_complete(two, ["A", "B"], ITERS)
    cfg = yaml.safe_load(run_base(runs["threads2"].res, "acrobot", "copier").with_suffix(".yaml").read_text())
    assert cfg["torch_threads"] == 2
    assert without_wall(two) == without_wall(one)


# ------------------------------------------------------------------- evaluation, Theorem 2, env=gym


def test_env_gym_cartpole_run_completes_under_its_gymnasium_id(runs):
    r = ok(runs["cp"])
    assert sorted(p.name for p in r.res.iterdir()) == ["CartPole-v1"]
    stem = cp_stem(r)
    rows = cp_rows(r)
    assert_complete(rows, ["A", "B"], CP_ITERS)
    assert json.loads(stem.with_suffix(".json").read_text())["status"] == "complete"
    assert yaml.safe_load(stem.with_suffix(".yaml").read_text())["env"]["id"] == "CartPole-v1"
    evaluated = [row for row in rows if not nan(row["return_mean"])]
    assert sorted({int(row["iteration"]) for row in evaluated}) == [5, 10]  # eval_every=5
    # a CartPole return is the number of steps balanced, at most the 500-step limit
    assert all(1 <= float(row["return_mean"]) <= 500 for row in evaluated)


def test_stochastic_evaluation_differs_from_greedy_and_repeats(runs):
    stoch, stoch2 = cp_rows(runs["stoch"]), cp_rows(runs["stoch2"])
    # the same command twice: the same rows
    assert without_wall(stoch2) == without_wall(stoch)
    ev = [i for i, row in enumerate(stoch) if not nan(row["return_mean"])]
    assert len(ev) == 4  # iterations 5 and 10, views A and B
    assert [i for i, row in enumerate(stoch) if not nan(row["stoch_return_mean"])] == ev
    assert all(1 <= float(stoch[i]["stoch_return_mean"]) <= 500 for i in ev)  # CartPole's range
    # sampled actions give other episodes than greedy ones (measured: all four returns differ)
    assert [stoch[i]["return_mean"] for i in ev] != [stoch[i]["stoch_return_mean"] for i in ev]


def test_evaluation_leaves_training_alone(runs):
    # evaluated at iterations 5 and 10 against only at 10: evaluation has its own RNG and envs, so
    # every training and diagnostic column is the same, and so are the evaluations at iteration 10
    often, rare = cp_rows(runs["stoch"]), cp_rows(runs["rare_eval"])
    assert_complete(rare, ["A", "B"], CP_ITERS)
    assert [i for i, row in enumerate(rare) if not nan(row["return_mean"])] == [2 * CP_ITERS - 2, 2 * CP_ITERS - 1]
    mid = [i for i, row in enumerate(often) if int(row["iteration"]) == 5]
    for i in mid:
        for c in (*EVAL_COLS, "stoch_return_mean", "stoch_return_std"):
            often[i][c] = rare[i][c]
    assert without_wall(often) == without_wall(rare)
    # policy_bits only enters the bound: with it dropped, the 1-bit run's rows are the same
    cols = ("theorem2_bound",)
    assert drop(cp_rows(runs["cp"]), cols) == drop(cp_rows(runs["stoch"]), cols)


def bound_by_brute_force(agreement: float, bound: float, n: int, k: int, bits: float, sigma: float) -> list:
    """Every count table (N(a^B=0), N(both=0), N(both=1)) of n states, k = 2, whose agreement is
    ``agreement`` and whose Theorem 2 bound (written out from the paper, vectorised) is ``bound``."""
    assert k == 2
    agree = round(agreement * n)
    assert agree / n == agreement  # the agreement is a count over n states
    c = math.log(2) * (bits + bits) + math.log(2 * k / sigma)
    s0 = np.arange(0, n + 1)[None, :]  # N(a^A = 0, a^B = 0)
    s1 = agree - s0  # N(a^A = 1, a^B = 1)
    hits = []
    for start in range(1, n, 256):
        nb0 = np.arange(start, min(start + 256, n))[:, None]  # N(a^B = 0); N(a^B = 1) = n - nb0 >= 1
        valid = (s0 <= nb0) & (s1 >= 0) & (s1 <= n - nb0)
        bs = []
        for ni, si in ((nb0, s0), (n - nb0, s1)):
            p_same = si / ni  # P-hat(a^A = i | a^B = i)
            eps = np.sqrt(c / (2 * ni))
            zeta = p_same - (1 - p_same) - 2 * eps
            with np.errstate(divide="ignore", invalid="ignore"):
                bs.append(np.where(zeta > 0, ((1 - p_same) + eps) / zeta, np.inf))
        hit = valid & np.isclose(np.maximum(*bs), bound, rtol=1e-12, atol=0)
        hits += [(int(nb0[i, 0]), int(j)) for i, j in zip(*np.nonzero(hit))]
    return hits


def test_theorem2_bound_finite_with_small_policy_bits(runs):
    rows, default_bits = cp_rows(runs["cp"]), cp_rows(runs["stoch"])
    cfg = yaml.safe_load(cp_stem(runs["cp"]).with_suffix(".yaml").read_text())
    assert cfg["diagnostics"] == {"sigma": 0.05, "policy_bits": 1.0}
    last = [row for row in rows if int(row["iteration"]) == CP_ITERS]
    # measured: 0.079 (A) and 0.092 (B), with agreement 0.993 and 0.985
    for row in last:
        b = float(row["theorem2_bound"])
        assert 0 < b <= 1, row
        # a floor by hand: the rarer action has N(a^B = i) <= 2048 / 2, so its eps_i is at least
        # sqrt((ln2 * (1 + 1) + ln(2 * 2 / 0.05)) / (2 * 1024)) = sqrt(5.7683 / 2048) = 0.0531,
        # and b_i >= eps_i / (1 - 2 eps_i) >= 0.053 / (1 - 0.106)
        assert b >= 0.053 / (1 - 2 * 0.053)
        # some table of counts on the 2048 states, with the row's agreement, gives exactly this
        # bound (a wrong k, sigma, |pi| or count would have to hit one of ~2M values to 1e-12)
        hits = bound_by_brute_force(float(row["agreement"]), b, CP_BATCH, 2, 1.0, 0.05)
        assert hits, f"no count table gives bound {b} at agreement {row['agreement']}"
    # with the default |pi| (32 bits per parameter: thousands of bits), eps_i > 1 on 2048 states
    assert all(nan(row["theorem2_bound"]) for row in default_bits)


# --------------------------------------------------------------------------------------- metadata


def git_head() -> str | None:
    pkg = Path(copier_run.__file__).resolve().parent
    p = subprocess.run(["git", "rev-parse", "HEAD"], cwd=pkg, capture_output=True, text=True)
    return p.stdout.strip() if p.returncode == 0 else None


def test_metadata_fields(runs):
    stem = cp_stem(runs["cp"])
    meta = json.loads(stem.with_suffix(".json").read_text())
    rows = cp_rows(runs["cp"])
    timing = meta["timing_s"]
    assert set(timing) == {"rollout", "buffer", "exchange", "update", "aux_loss", "diagnostics", "evaluation", "checkpoint"}
    assert all(v >= 0 for v in timing.values())
    # the parts are disjoint stretches of the run (each rounded to 1 ms)
    assert sum(timing.values()) <= meta["wall_time_s"] + 0.001 * len(timing)
    assert timing["rollout"] > 0 and timing["evaluation"] > 0
    assert meta["train_timesteps"] == 40960  # 2 views x 10 iterations x 2048 steps
    assert meta["steps_per_s"] == pytest.approx(meta["train_timesteps"] / meta["wall_time_s"], rel=1e-3)
    # CartPole pays reward 1 per step, so an evaluation takes exactly sum(returns) steps:
    # eval_episodes x (greedy + sampled-action return_mean) summed over the evaluated rows
    evaluated = [float(r["return_mean"]) + float(r["stoch_return_mean"]) for r in rows if not nan(r["return_mean"])]
    assert meta["eval_timesteps"] > 0
    assert meta["eval_timesteps"] == round(2 * sum(evaluated))
    assert meta["git_commit"] == git_head()
    assert meta["iterations"] == CP_ITERS and meta["status"] == "complete"
    assert meta["started"] < meta["finished"]  # ISO 8601 UTC strings sort as times


def test_swimmer_run(runs):
    r = ok(runs["swimmer"])
    stem = r.res / "swimmer" / "odd_even" / "copier" / "seed_0"  # Swimmer's paper split
    rows = read_rows(stem.with_suffix(".csv"))
    assert_complete(rows, ["A", "B"], 2)
    assert [int(row["timesteps"]) for row in rows] == [2048, 2048, 4096, 4096]  # 256 x 8 per iteration
    cfg = yaml.safe_load(stem.with_suffix(".yaml").read_text())
    assert cfg["env"]["learner"]["gamma"] == 0.9999
    assert (cfg["learner"]["gamma"], cfg["learner"]["n_steps"], cfg["learner"]["n_envs"]) == (0.9999, 256, 8)
    last = [row for row in rows if int(row["iteration"]) == 2]
    assert all(math.isfinite(float(row["return_mean"])) for row in last)
    assert all(math.isfinite(float(row["kl"])) and float(row["kl"]) >= 0 for row in rows)
    # Swimmer never terminates: each evaluation episode is the 1000-step limit (2 views x 1 episode,
    # greedy and sampled)
    assert json.loads(stem.with_suffix(".json").read_text())["eval_timesteps"] == 2 * 2 * 1000


# ----------------------------------------------------------------------------------- summarize.py


def test_summarize_prints_mean_and_std_over_seeds(runs):
    ok(runs["cp"]), ok(runs["cp_seed1"])
    folder = runs["cp"].res
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "summarize.py"), str(folder)], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith(f"| {folder} ")]
    assert len(lines) == 2, p.stdout
    finals = {}
    for seed in (0, 1):
        rows = cp_rows(runs["cp"], seed)
        for row in rows:
            if int(row["iteration"]) == CP_ITERS:
                finals.setdefault(row["view"], []).append(row)
    for view, line in zip(("A", "B"), lines):
        rets = [float(r["return_mean"]) for r in finals[view]]
        kls = [float(r["kl"]) for r in finals[view]]
        assert rets[0] != rets[1]  # two seeds, two returns: a std worth checking
        cell = f"{statistics.mean(rets):.1f} ± {statistics.stdev(rets):.1f}"
        want = f"| {folder} | CartPole-v1 | full | copier | {view} | {cell} | 2 | {statistics.mean(kls):.3f} |"
        assert line == want


# ------------------------------------------------------------------------------------- --cfg job


def test_cfg_job_prints_the_composed_config(tmp_path):
    p = subprocess.run([*cli(), "--cfg", "job", "lam=0.7", f"results_dir={tmp_path / 'res'}"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120, env=child_env())
    assert p.returncode == 0, p.stderr
    cfg = yaml.safe_load(p.stdout)
    assert cfg["lam"] == 0.7
    assert cfg["env"]["id"] == "Acrobot-v1" and cfg["method"] == "copier"  # the rest: the defaults
    assert list(tmp_path.iterdir()) == [], "--cfg job wrote something"


# ------------------------------------------------------------------------ wall time across a resume


def test_wall_time_is_summed_across_a_resume(runs, tmp_path):
    reference = read_rows(run_base(ok(runs["linear"]).res, "acrobot", "copier").with_suffix(".csv"))
    killed = run_killed_at(tmp_path, 6, *LINEAR)  # rows 1..6 on disk, checkpoint at iteration 3
    stem = run_base(killed.res, "acrobot", "copier")
    before = read_rows(stem.with_suffix(".csv"))
    assert max(int(r["iteration"]) for r in before) == 6
    wall_at = {int(r["iteration"]): float(r["wall_time_s"]) for r in before}
    t = time.monotonic()
    ok(run_cli(tmp_path, *LINEAR))
    resume_s = time.monotonic() - t
    rows = read_rows(stem.with_suffix(".csv"))
    meta = json.loads(stem.with_suffix(".json").read_text())
    assert without_wall(rows) == without_wall(reference)  # the linear schedule resumes at lam_4 = 4/7
    # rows up to the checkpoint keep their wall times, byte for byte
    assert [r["wall_time_s"] for r in rows[:6]] == [r["wall_time_s"] for r in before[:6]]
    # the clock continues from the checkpoint's wall time: never below it, never going back, and
    # it adds no more than the resumed process lived
    walls = [float(r["wall_time_s"]) for r in rows]
    assert walls == sorted(walls)
    assert min(walls[6:]) >= wall_at[3]
    assert wall_at[3] <= meta["wall_time_s"] <= wall_at[3] + 0.001 + resume_s  # rows: rounded to 1 ms
    assert meta["wall_time_s"] >= walls[-1]
