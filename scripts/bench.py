"""Throughput benchmark: the runner against the raw simulator and plain SB3 PPO.

    python scripts/bench.py [--steps 200000] [--envs acrobot hopper] [--out results/bench/bench.csv]

In one process, back to back, with the same training env steps per mode and one torch thread:
  raw      env.step with random actions and resets (the ceiling)
  sb3_ppo  SB3 PPO on the full state, MLP (64, 32) tanh, 8 envs
  single   copier-run method=single learner=pg
  copier   copier-run method=copier learner=pg exchange=interactive
steps_per_s = training env steps / wall seconds of the whole run (evaluation and checkpoints
included; evaluation steps are reported apart). Peak RSS is sampled during each mode.
``--memory`` also runs copier on Hopper at 50k and 512k steps in child processes and compares
their peak RSS (buffers must not grow with the budget).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

ENV_IDS = {"acrobot": "Acrobot-v1", "swimmer": "Swimmer-v5", "hopper": "Hopper-v5"}
COLUMNS = ["env", "mode", "steps", "seconds", "steps_per_s", "peak_rss_mb", "eval_steps"]


class PeakRSS:
    """Samples this process's resident memory every 20 ms while in the ``with`` block."""

    def __init__(self):
        self.proc, self.peak, self._stop = psutil.Process(), 0, threading.Event()

    def _run(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, self.proc.memory_info().rss)
            self._stop.wait(0.02)

    def __enter__(self):
        self.peak = self.proc.memory_info().rss
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, self.proc.memory_info().rss)


def bench_raw(env_id: str, steps: int) -> dict:
    import gymnasium as gym

    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return {"steps": steps, "seconds": time.perf_counter() - t, "eval_steps": 0}


def bench_sb3_ppo(env_id: str, steps: int) -> dict:
    import torch as th
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(env_id, n_envs=8, seed=0)
    model = PPO("MlpPolicy", env, n_steps=256, seed=0, device="cpu",
                policy_kwargs=dict(net_arch=[64, 32], activation_fn=th.nn.Tanh))
    t = time.perf_counter()
    model.learn(steps)
    return {"steps": model.num_timesteps, "seconds": time.perf_counter() - t, "eval_steps": 0}


def bench_runner(env: str, method: str, steps: int, results_dir: str) -> dict:
    """A full copier-run (evaluation and checkpoints at their defaults), composed in-process."""
    from hydra import compose, initialize_config_dir

    from copier_run.cli import CONFIGS
    from copier_run.families import make_plan
    from copier_run.control.runner import run

    budget = steps // 2 if method == "single" else steps  # single trains each of 2 views on the budget
    overrides = [f"env={env}", f"method={method}", "learner=pg", f"total_timesteps={budget}",
                 f"results_dir={results_dir}", "quiet=true", "overwrite=true"]
    if method == "copier":
        overrides.append("exchange=interactive")
    with initialize_config_dir(CONFIGS, version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    plan = make_plan(cfg)
    t = time.perf_counter()
    run(plan)
    seconds = time.perf_counter() - t
    meta = json.loads(plan.paths.meta.read_text())
    return {"steps": meta["train_timesteps"], "seconds": seconds, "eval_steps": meta["eval_timesteps"],
            "timing": meta["timing_s"]}


def child_peak_rss_mb(args: list[str]) -> float:
    """Peak RSS of a child process (ru_maxrss of that child alone, via wait4)."""
    p = subprocess.Popen(args, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(p.pid, 0)
    if status != 0:
        raise RuntimeError(f"{' '.join(args)} failed with status {status}")
    return usage.ru_maxrss / 1024


def memory_check(results_dir: str) -> dict:
    exe = [sys.executable, "-m", "copier_run.cli", "env=hopper", "quiet=true", "overwrite=true", f"results_dir={results_dir}"]
    small = child_peak_rss_mb(exe + ["total_timesteps=50000"])
    large = child_peak_rss_mb(exe + ["total_timesteps=512000"])
    return {"rss_50k_mb": round(small, 1), "rss_512k_mb": round(large, 1), "ratio": round(large / small, 3)}


def markdown(path: Path) -> str:
    """The performance table (docs/performance.md), with each mode's rate relative to raw on the same env."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    raw = {r["env"]: float(r["steps_per_s"]) for r in rows if r["mode"] == "raw"}
    lines = ["| env | mode | steps | seconds | steps/s | / raw | peak RSS (MB) | eval steps |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ratio = f"{float(r['steps_per_s']) / raw[r['env']]:.2f}" if r["env"] in raw else ""
        lines.append(f"| {r['env']} | {r['mode']} | {r['steps']} | {r['seconds']} | {r['steps_per_s']} | {ratio} | {r['peak_rss_mb']} | {r['eval_steps']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000, help="training env steps per mode")
    ap.add_argument("--envs", nargs="+", default=["acrobot", "hopper"], choices=sorted(ENV_IDS))
    ap.add_argument("--modes", nargs="+", default=["raw", "sb3_ppo", "single", "copier"])
    ap.add_argument("--out", type=Path, default=Path("results/bench/bench.csv"))
    ap.add_argument("--memory", action="store_true", help="also compare peak RSS of 50k and 512k Hopper runs")
    ap.add_argument("--table", type=Path, help="print a bench CSV as a markdown table (nothing is run)")
    args = ap.parse_args(argv)
    if args.table:
        print(markdown(args.table))
        return 0
    if args.steps < 4096:
        print(f"bench: error: --steps={args.steps}: need at least 4096 (two 2048-step batches)", file=sys.stderr)
        return 2
    import torch as th

    th.set_num_threads(1)
    rows, shares = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for env in args.envs:
            for mode in args.modes:
                with PeakRSS() as mem:
                    if mode == "raw":
                        r = bench_raw(ENV_IDS[env], args.steps)
                    elif mode == "sb3_ppo":
                        r = bench_sb3_ppo(ENV_IDS[env], args.steps)
                    else:
                        r = bench_runner(env, mode, args.steps, tmp)
                if "timing" in r:
                    shares[(env, mode)] = r["timing"], r["seconds"]
                rows.append({"env": env, "mode": mode, "steps": r["steps"], "seconds": round(r["seconds"], 3),
                             "steps_per_s": round(r["steps"] / r["seconds"], 1),
                             "peak_rss_mb": round(mem.peak / 2**20, 1), "eval_steps": r["eval_steps"]})
                print(f"{env:8s} {mode:8s} {rows[-1]['steps_per_s']:>10.1f} steps/s  ({rows[-1]['seconds']:.1f} s)", flush=True)
        memory = memory_check(tmp) if args.memory else None
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = args.out.with_name(args.out.name + ".tmp")
    with open(tmp_out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp_out, args.out)

    rate = {(r["env"], r["mode"]): r["steps_per_s"] for r in rows}
    print(f"\nwrote {args.out}")
    for env in args.envs:
        for a, b in (("copier", "raw"), ("single", "raw"), ("copier", "single"), ("copier", "sb3_ppo")):
            if (env, a) in rate and (env, b) in rate:
                print(f"{env:8s} {a}/{b}: {rate[(env, a)] / rate[(env, b)]:.2f}")
        if (env, "copier") in shares:
            timing, total = shares[(env, "copier")]
            parts = {"rollouts": timing["rollout"] + timing["buffer"], "exchange + aux loss": timing["exchange"] + timing["aux_loss"],
                     "update": timing["update"], "diagnostics": timing.get("diagnostics", 0.0),
                     "evaluation": timing["evaluation"], "checkpoints": timing["checkpoint"]}
            print(f"{env:8s} copier wall time: " + ", ".join(f"{k} {100 * v / total:.0f}%" for k, v in parts.items()))
    if memory:
        print(f"hopper copier peak RSS: 50k {memory['rss_50k_mb']} MB, 512k {memory['rss_512k_mb']} MB (ratio {memory['ratio']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
