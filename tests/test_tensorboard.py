"""``logger=tensorboard``: event files beside the CSV hold the CSV's columns and SB3's training
scalars at the rows' steps; the default (``logger=csv``) writes no ``.tb`` folder."""

from __future__ import annotations

import csv
import math

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from test_cli import BATCH, TINY, ok, run_base, run_many

ITERS = 4096 // 2 // BATCH  # TINY: copier's iterations (two views)


def scalars(folder) -> dict[str, list[tuple[int, float]]]:
    ea = EventAccumulator(str(folder), size_guidance={"scalars": 0})  # 0: keep every event
    ea.Reload()
    return {tag: [(e.step, e.value) for e in ea.Scalars(tag)] for tag in ea.Tags()["scalars"]}


def test_tensorboard_events_mirror_the_csv_and_sb3_scalars(tmp_path):
    runs = run_many({"tb": (tmp_path / "tb", [*TINY, "logger=tensorboard"]), "csv": (tmp_path / "csv", list(TINY))})
    tb, default = ok(runs["tb"]), ok(runs["csv"])
    assert not run_base(default.res, "acrobot", "copier").with_suffix(".tb").exists()
    assert not list(default.res.rglob("*.tb"))

    stem = run_base(tb.res, "acrobot", "copier")
    with open(stem.with_suffix(".csv"), newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert sorted(p.name for p in stem.with_suffix(".tb").iterdir()) == ["A", "B"]
    for view in ("A", "B"):
        got = scalars(stem.with_suffix(".tb") / view)
        mine = [r for r in rows if r["view"] == view]
        assert len(mine) == ITERS
        want = [(int(r["timesteps"]), float(r["return_mean"])) for r in mine if not math.isnan(float(r["return_mean"]))]
        assert len(want) == ITERS  # eval_every=1: every iteration is evaluated
        assert [s for s, _ in got["copier/return_mean"]] == [s for s, _ in want]
        assert [v for _, v in got["copier/return_mean"]] == pytest.approx([v for _, v in want], rel=1e-6)
        stoch = [float(r["stoch_return_mean"]) for r in mine]
        assert [v for _, v in got["copier/stoch_return_mean"]] == pytest.approx(stoch, rel=1e-6)
        kl = got["copier/kl"]
        assert [s for s, _ in kl] == [int(r["timesteps"]) for r in mine]  # one event per iteration
        assert [v for _, v in kl] == pytest.approx([float(r["kl"]) for r in mine], rel=1e-5)
        # VPG's own train() scalars, dumped once per iteration at the model's num_timesteps
        assert [s for s, _ in got["train/policy_gradient_loss"]] == [k * BATCH for k in range(1, ITERS + 1)]
        assert len(got["train/entropy_loss"]) == ITERS


def test_bad_logger_value_is_rejected_by_the_schema():
    from hydra import compose, initialize_config_dir
    from hydra.errors import ConfigCompositionException

    from copier_run.cli import CONFIGS

    with initialize_config_dir(CONFIGS, version_base="1.3"):
        assert compose("config").logger.value == "csv"
        assert compose("config", overrides=["logger=tensorboard"]).logger.value == "tensorboard"
        with pytest.raises(ConfigCompositionException, match="nosuch"):
            compose("config", overrides=["logger=nosuch"])
