"""The views teach each other, and CoPiEr learns: end to end through the ``copier-run`` CLI.

Every run here has a fixed seed, and runs are deterministic on one machine (same seed -> the same
CSV, wall time aside), so the thresholds below are exact for these seeds; each one is chosen with a
wide margin below/above what was measured, and the comment next to it says what was measured.
"""

from __future__ import annotations

import math

import pytest

from test_cli import TINY, ok, read_rows, run_base, run_many

#: TINY (8 iterations of 256 steps per view), evaluated only at the last iteration, once: the
#: teaching tests look at training and diagnostic columns, evaluation only costs time here
TEACH = [*TINY, "eval_every=100", "eval_episodes=1", "lam=1"]
ITERS = 4096 // 2 // 256

#: the learning run: 60k env steps (30k per view, 14 iterations of 2048 steps), default settings
LEARN = ["total_timesteps=60000", "quiet=true"]
LEARN_ITERS = 60000 // 2 // 2048
#: A random policy on Acrobot-v1 scores -500 (it never swings up within the 500-step limit), as do
#: both views of every TINY run here. At seed 0 the 60k run ends at -81.4 (A) and -87.1 (B) (the
#: full default run, 200k steps, at -81.0 and -81.3; both measured with env.lam = 0.003). -150 is
#: far above random and leaves ~60 of margin below what was measured.
LEARN_THRESHOLD = -150.0


@pytest.fixture(scope="module")
def runs(tmp_path_factory, shared_runs):
    base = tmp_path_factory.mktemp("teaching")
    # made once per session (conftest.py; test_cli's exchange tests read them too): [*TEACH,
    # "exchange=none"] and, Hopper episodes ending early (the hopper falls) so that both views finish
    # training episodes in every iteration and a teacher can be chosen, [*TEACH, "env=hopper",
    # "exchange=trajectory"]
    shared = {k: shared_runs.start(f"teach-{k}") for k in ("none", "trajectory")}
    jobs = {
        "kl": [*TEACH],
        "bc": [*TEACH, "exchange.loss=bc"],
        "learn": LEARN,
    }
    return {**run_many({k: (base / k, v) for k, v in jobs.items()}), **{k: f.result() for k, f in shared.items()}}


def rows_of(r, env="acrobot"):
    return read_rows(run_base(ok(r).res, env, "copier").with_suffix(".csv"))


def final(rows, n):
    return {row["view"]: row for row in rows if int(row["iteration"]) == n}


@pytest.mark.parametrize("loss", ["kl", "bc"])
def test_interactive_exchange_pulls_the_views_together(runs, loss):
    """With lam = 1 the final KL between the views is many times smaller than with no exchange."""
    taught = final(rows_of(runs[loss]), ITERS)
    alone = final(rows_of(runs["none"]), ITERS)
    assert set(taught) == set(alone) == {"A", "B"}
    # Measured at seed 0: no exchange ends at KL 0.171 (A) and 0.313 (B); exchange.loss=kl at
    # 0.0062 and 0.0081 (28x, 38x smaller), exchange.loss=bc at 0.021 and 0.023 (8x, 14x smaller).
    # The claim tested is "many times smaller": a factor 5, below the smallest measured ratio (8x).
    for v in ("A", "B"):
        k_taught, k_alone = float(taught[v]["kl"]), float(alone[v]["kl"])
        assert math.isfinite(k_taught) and math.isfinite(k_alone)
        assert k_taught * 5 <= k_alone, f"view {v}: KL {k_taught} with exchange.loss={loss}, {k_alone} without"
    # and the exchange did run, with the weight asked for: lam 1 on every row, a finite aux loss
    teach_rows = rows_of(runs[loss])
    assert {float(r["lam"]) for r in teach_rows} == {1.0}
    assert all(math.isfinite(float(r["aux_loss"])) for r in teach_rows)


def test_bc_exchange_makes_the_greedy_actions_agree(runs):
    """BC on the partner's most likely action: the greedy actions end up (nearly) identical."""
    # Measured at seed 0: agreement 1.0 for both views at iteration 8 with bc, 0.25 and 0.13 with
    # no exchange; 0.9 is the threshold (about 1/3 is what two unrelated 3-action policies give).
    bc, alone = final(rows_of(runs["bc"]), ITERS), final(rows_of(runs["none"]), ITERS)
    for v in ("A", "B"):
        assert float(bc[v]["agreement"]) >= 0.9 > float(alone[v]["agreement"])


def test_trajectory_exchange_teacher_has_the_higher_sampled_return(runs):
    """Algorithm 2: the teacher is the view whose training episodes returned more this iteration."""
    rows = rows_of(runs["trajectory"], env="hopper")
    by_it: dict[int, dict[str, dict]] = {}
    for row in rows:
        by_it.setdefault(int(row["iteration"]), {})[row["view"]] = row
    assert sorted(by_it) == list(range(1, ITERS + 1))
    taught_iterations = 0
    for it, group in by_it.items():
        for row in group.values():
            t = row["teacher"]
            if not t:
                continue
            taught_iterations += 1
            teacher_ret, own_ret = float(group[t]["train_return_mean"]), float(row["train_return_mean"])
            assert teacher_ret > own_ret, f"iteration {it}: teacher {t} returned {teacher_ret}, view {row['view']} {own_ret}"
            assert float(row["lam"]) == 1.0 and math.isfinite(float(row["aux_loss"])), row
    # Measured: a teacher in all 8 iterations (both views finish episodes in every Hopper batch);
    # at least half of them must have one, or this test would check (almost) nothing.
    assert taught_iterations >= ITERS // 2, f"only {taught_iterations} iterations had a teacher"


def test_default_acrobot_run_learns_in_both_views(runs):
    rows = rows_of(runs["learn"])
    last = final(rows, LEARN_ITERS)
    assert set(last) == {"A", "B"}
    for v, row in last.items():
        assert float(row["return_mean"]) >= LEARN_THRESHOLD, f"view {v} ends at {row['return_mean']}"
