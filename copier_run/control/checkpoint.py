"""Checkpoints: every policy as an SB3 zip (weights and optimiser), plus the run's RNG and env state.

Each checkpoint is a folder ``iter_<n>`` that is complete only once its ``COMPLETE`` marker exists;
older ones are deleted after a newer one completes, so a kill at any moment leaves at least one
complete checkpoint (or none before the first), never a half-written one that would be loaded.
"""

from __future__ import annotations

import pickle
import random
import shutil
from pathlib import Path

import numpy as np
import torch as th

from copier_run.control import envs as envlib
from copier_run.errors import DamagedError
from copier_run.control.learners.aux import AuxOptimizer

MARKER = "COMPLETE"


def latest(root: Path) -> Path | None:
    done = sorted(p for p in root.glob("iter_*") if (p / MARKER).exists()) if root.exists() else []
    return done[-1] if done else None


def iteration_of(path: Path | None) -> int:
    """The iteration a checkpoint folder ``iter_<n>`` was taken at (0 for no checkpoint)."""
    return int(path.name.split("_")[1]) if path is not None else 0


def _model_state(model) -> dict:
    extra = {"num_timesteps": model.num_timesteps, "_n_updates": model._n_updates}
    if hasattr(model, "baseline"):
        extra["baseline_coeffs"] = model.baseline.coeffs
        extra["episodes"] = model.episodes
    return extra


def save(root: Path, iteration: int, agents, run_state: dict) -> Path:
    """Write checkpoint ``iter_<iteration>`` for ``agents`` (runner.Agent) and extra run state."""
    target = root / f"iter_{iteration:06d}"
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    state = {
        "iteration": iteration,
        "run": run_state,
        "np_global": np.random.get_state(),
        "py_random": random.getstate(),
        "torch": th.get_rng_state(),
        "agents": {},
    }
    for a in agents:
        a.learner.model.save(target / f"{a.name}.zip")
        state["agents"][a.name] = {
            "model": _model_state(a.learner.model),
            "aux_rng": a.learner.aux.rng.bit_generator.state,
            "collector": a.collector.state(),
            "envs": [envlib.get_state(e) for e in a.collector.envs],
        }
    with open(target / "state.pkl", "wb") as f:
        pickle.dump(state, f)
    (target / MARKER).write_text("ok\n")
    for old in root.glob("iter_*"):
        if old != target:
            shutil.rmtree(old, ignore_errors=True)
    return target


def load(path: Path, agents) -> dict:
    """Restore ``agents`` in place from checkpoint folder ``path``; returns the saved run state.

    Raises DamagedError naming the file if the checkpoint cannot be loaded. The runner loads it
    before it changes anything on disk, so a refused resume leaves the CSV as it was.
    """
    state_file = path / "state.pkl"
    try:
        with open(state_file, "rb") as f:
            state = pickle.load(f)
        mine = {a.name: state["agents"][a.name] for a in agents}
        if state["iteration"] != iteration_of(path):
            raise ValueError(f"it holds iteration {state['iteration']!r}, not {iteration_of(path)}")
        missing = {"wall", "started", "timing", "eval_steps"} - set(state["run"])  # what the runner reads next
        if missing:
            raise KeyError(", ".join(sorted(missing)))
    except Exception as exc:  # a file written by us that does not load is damaged, whatever the error
        raise _damaged(state_file, exc) from None
    for a in agents:
        zip_file = path / f"{a.name}.zip"
        model = a.learner.model
        wrapped = model.policy.optimizer
        # SB3 loads optimiser state only into a real torch optimiser: unwrap while loading.
        model.policy.optimizer = wrapped.optimizer if isinstance(wrapped, AuxOptimizer) else wrapped
        try:
            model.set_parameters(str(zip_file), exact_match=True, device="cpu")
        except Exception as exc:
            raise _damaged(zip_file, exc) from None
        finally:
            model.policy.optimizer = wrapped
    try:
        for a in agents:
            s = mine[a.name]
            model = a.learner.model
            model.num_timesteps = s["model"]["num_timesteps"]
            model._n_updates = s["model"]["_n_updates"]
            if "baseline_coeffs" in s["model"]:
                model.baseline.coeffs = s["model"]["baseline_coeffs"]
                model.episodes = s["model"]["episodes"]
            a.learner.aux.rng.bit_generator.state = s["aux_rng"]
            a.collector.set_state(s["collector"])
            a.collector.envs = [envlib.set_state(e, es) for e, es in zip(a.collector.envs, s["envs"])]
        np.random.set_state(state["np_global"])
        random.setstate(state["py_random"])
        th.set_rng_state(state["torch"])
    except Exception as exc:
        raise _damaged(state_file, exc) from None
    return state


def _damaged(file: Path, exc: Exception) -> DamagedError:
    why = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ""
    return DamagedError(
        f"{file}: the checkpoint cannot be loaded ({type(exc).__name__}{': ' + why if why else ''}); "
        f"delete {file.parent} to resume from an earlier checkpoint or the start, or use overwrite=true"
    )
