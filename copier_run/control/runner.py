"""Algorithm 1 of the paper (CoPiEr) and its baselines, with records, checkpoints and resume.

Every method runs through :func:`train_loop`: per iteration, each policy collects a batch in its
own view, EXCHANGE turns the batches into auxiliary targets (CoPiEr only), each policy UPDATEs with
its learner's own gradient steps plus the auxiliary loss, and the iteration's rows are written.
"""

from __future__ import annotations

import errno
import json
import shutil
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone

import gymnasium as gym
import numpy as np
import torch as th
from omegaconf import OmegaConf

from copier_run.control import checkpoint, diagnostics, exchange, learners, tblog
from copier_run.console import say
from copier_run.control.envs import make_envs
from copier_run.errors import ConfigError, DamagedError, RunError
from copier_run.interrupt import Interrupted, Signals
from copier_run.control.plan import Plan, PolicySpec
from copier_run.config import RUNTIME_KEYS, saved_config
from copier_run.records import CsvCheck, CsvLog, check_csv, diff_configs, metadata_dict, truncate, write_json, write_text
from copier_run.lifecycle import run_once
from copier_run.control.rollout import Collector, NumpyActor, evaluate, to_buffer
from copier_run.control.views import MaskInput, UnionInput, View, ViewInput

EVAL_SEED = 1_000_000  # evaluation episodes use seeds disjoint from training envs


@dataclass
class Agent:
    """A policy in training: its learner, what it sees, its envs, and how it is evaluated."""

    spec: PolicySpec
    learner: learners.Learner
    inputs: object
    collector: Collector
    eval_inputs: list[tuple[str, object]]
    eval_envs: list[gym.Env]

    @property
    def name(self) -> str:
        return self.spec.name


class Progress:
    """A tqdm bar on a terminal, a plain line per evaluation otherwise; nothing when quiet."""

    def __init__(self, total: int, start: int, quiet: bool):
        self.quiet, self.bar = quiet, None
        if not quiet and sys.stdout.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=start, unit="it", dynamic_ncols=True)

    def update(self, it: int, n: int, steps: int, returns: dict[str, float], sps: float, evaluated: bool) -> None:
        ret = "  ".join(f"{k}: {v:.1f}" for k, v in returns.items())
        if self.bar is not None:
            self.bar.set_postfix_str(f"steps {steps} {ret}")
            self.bar.update(1)
        elif not self.quiet and evaluated:
            say(f"iter {it}/{n}  steps {steps}  {ret}  ({sps:.0f} steps/s)")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def config_dict(cfg) -> dict:
    return OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)


#: keys only CoPiEr reads: a baseline (single, union, full) run is the same run whatever they say,
#: so a rerun after env.lam changed (or with another exchange) finds it complete, not "different"
COPIER_ONLY_KEYS = ("lam", "lam_schedule", "lam_final", "exchange")


def comparable(d: dict) -> dict:
    skip = RUNTIME_KEYS + (COPIER_ONLY_KEYS if d.get("method") != "copier" else ())
    out = {k: v for k, v in d.items() if k not in skip}
    if isinstance(out.get("env"), dict):  # env.lam is only the default of lam, compared resolved
        out["env"] = {k: v for k, v in out["env"].items() if k != "lam"}
    return out


def build_agents(plan: Plan) -> list[Agent]:
    cfg = plan.cfg
    seeds = np.random.SeedSequence(cfg.seed).generate_state(len(plan.policies) * 2)
    agents = []
    for j, spec in enumerate(plan.policies):
        lcfg = spec.learner
        if spec.name == "union":
            inputs = UnionInput(spec.train_views, lcfg.n_envs)
            evals = [(v.name, MaskInput(v)) for v in spec.train_views]
        elif spec.name == "full":
            full_view = View("full", tuple(range(plan.observation_space.shape[0])), plan.observation_space.shape[0])
            inputs = ViewInput(full_view)
            evals = [("full", inputs)]
        else:
            inputs = ViewInput(spec.train_views[0])
            evals = [(spec.name, inputs)]
        obs_space = gym.spaces.Box(-np.inf, np.inf, (inputs.dim,), np.float32)
        learner = learners.build(lcfg, obs_space, plan.action_space, int(seeds[2 * j] % 2**31))
        kwargs = OmegaConf.to_container(cfg.env.kwargs)
        env_seed = cfg.seed * 10_000 + j * 100
        collector = Collector(make_envs(cfg.env.id, kwargs, lcfg.n_envs, env_seed), plan.action_space, int(seeds[2 * j + 1]))
        collector.reset(env_seed)
        eval_envs = make_envs(cfg.env.id, kwargs, min(cfg.eval_episodes, 8), EVAL_SEED)
        agents.append(Agent(spec, learner, inputs, collector, evals, eval_envs))
    return agents


def lam_at(cfg, it: int, n: int) -> float:
    if cfg.lam_schedule.value == "linear" and n > 1:
        return cfg.lam + (cfg.lam_final - cfg.lam) * (it - 1) / (n - 1)
    return cfg.lam


@dataclass
class Decision:
    """What to do with what is on disk: start ``fresh``, ``resume`` from ``ckpt``, or skip a
    ``complete`` run; ``keep`` rows of iterations up to it survive; ``note`` says what is repaired."""

    kind: str
    ckpt: object = None
    keep: int = 0
    note: str | None = None
    wipe: bool = False  # overwrite=true: delete the old run first


def row_labels(plan: Plan) -> list[str]:
    """The view column of one iteration's rows, in the order the runner writes them."""
    return [label for spec in plan.policies for label in spec.eval_views]


def derived_columns(plan: Plan):
    """For :func:`check_csv`: the values a row's iteration and the config fix, exactly as
    :func:`iteration` computes them, so an edited step count or weight is damage, not data.

    ``timesteps`` = iteration x the row's policy's n_steps x n_envs; ``total_timesteps`` = iteration
    x the sum of every policy's batch; ``lam``: the scheduled weight where the view had auxiliary
    targets, else 0 (CoPiEr interactive: every view every iteration; trajectory: the views a
    ``teacher`` handed demonstrations to; baselines and exchange=none: never); the four returns are
    NaN at iterations that are not evaluated.
    """
    cfg, n = plan.cfg, plan.iterations
    batch = {label: spec.learner.n_steps * spec.learner.n_envs for spec in plan.policies for label in spec.eval_views}
    total = sum(spec.learner.n_steps * spec.learner.n_envs for spec in plan.policies)
    mode = plan.exchange
    labels = row_labels(plan)
    nan = float("nan")

    def expected(it: int, row: dict) -> dict[str, tuple]:
        view = row["view"]
        out = {"timesteps": (it * batch[view],), "total_timesteps": (it * total,)}
        if mode == "interactive":
            out["teacher"], out["lam"] = ("",), (lam_at(cfg, it, n),)
        elif mode == "trajectory":
            out["teacher"] = ("", *(v for v in labels if v != view))
            out["lam"] = (lam_at(cfg, it, n) if row["teacher"] else 0.0,)
        else:
            out["teacher"], out["lam"] = ("",), (0.0,)
        if not (it % cfg.eval_every == 0 or it == n):
            out.update({c: (nan,) for c in ("return_mean", "return_std", "stoch_return_mean", "stoch_return_std")})
        return out

    return expected


def inspect(plan: Plan) -> Decision:
    """Decide from the files alone (reads only) what the run must do; refuses what it cannot trust.

    Raises ConfigError if the folder holds a run of another config (naming the differing keys),
    RunError if the CSV is damaged where its checkpoint cannot recompute it.
    """
    p, cfg = plan.paths, plan.cfg
    if cfg.overwrite:
        return Decision("fresh", wipe=True)
    if not p.config.exists():
        if p.csv.exists():
            raise ConfigError("results_dir", cfg.results_dir, f"{p.csv} exists without its config {p.config.name}; use overwrite=true")
        return Decision("fresh")
    old = saved_config(p.config)
    diffs = diff_configs(comparable(old), comparable(config_dict(cfg)))
    if diffs:
        raise ConfigError(
            "results_dir", cfg.results_dir,
            f"{p.csv} holds a run of a different config ({'; '.join(diffs)}); use overwrite=true or another results_dir",
        )
    # Complete only when the metadata says so (written after the final rows and checkpoint) and
    # the CSV holds exactly every row: anything else resumes, or is refused.
    status, meta_problem = read_status(p.meta)
    check = check_csv(p.csv, row_labels(plan), derived_columns(plan)) if p.csv.exists() else CsvCheck(0, None)
    good, problem = check.good, check.problem
    if good > plan.iterations:
        good, problem = plan.iterations, f"it has rows beyond the last iteration {plan.iterations}"
    if status == "complete" and good == plan.iterations and problem is None:
        return Decision("complete")
    ckpt = checkpoint.latest(p.ckpt)
    at = checkpoint.iteration_of(ckpt)
    if good < at:  # rows the checkpoint cannot give back
        raise DamagedError(
            f"{p.csv}: {problem or 'rows are missing'}; the rows up to the checkpoint at iteration {at} "
            f"cannot be recomputed; use overwrite=true to run it again"
        )
    since = f"the checkpoint at iteration {at}" if at else "the start"
    notes = []
    if meta_problem:
        notes.append(f"repairing {p.meta}: {meta_problem}; it is written again as the run resumes from {since}")
    if problem:
        notes.append(f"repairing {p.csv}: {problem}; recomputing the rows after iteration {at} from {since}")
    return Decision("resume", ckpt, at, "\n".join(notes) or None)


def read_status(meta) -> tuple[str | None, str | None]:
    """The status in a run's metadata (None if there is none) and what is wrong with the file, if anything.

    The metadata only says whether the run finished; the CSV and the checkpoint hold the run
    itself. So a metadata file that is not JSON counts as "not complete": the run resumes from
    its checkpoint (a finished run from its final one, which trains nothing) and writes it anew,
    rather than asking to throw the run away with overwrite=true.
    """
    if not meta.exists():
        return None, None
    try:
        data = json.loads(meta.read_text(encoding="utf-8"))
    except ValueError as exc:  # json.JSONDecodeError and UnicodeDecodeError both are
        return None, f"it is not JSON ({str(exc).splitlines()[0]})"
    except OSError as exc:  # a folder in its place, no permission: rewriting it would fail too
        raise DamagedError(f"{meta}: cannot be read ({exc.strerror}); delete it so the run resumes from its CSV and checkpoint, or use overwrite=true") from None
    if not isinstance(data, dict):
        return None, f"it is not a JSON object but {type(data).__name__} {json.dumps(data)[:40]}"
    return data.get("status"), None


def apply(plan: Plan, d: Decision) -> None:
    """Carry out a decision's writes (under the run's lock)."""
    p = plan.paths
    if d.wipe:
        for f in (p.csv, p.config, p.meta):
            f.unlink(missing_ok=True)
        shutil.rmtree(p.ckpt, ignore_errors=True)
        tblog.remove(p.csv)
    if p.csv.exists():
        truncate(p.csv, d.keep, len(row_labels(plan)))


def run(plan: Plan, multirun: bool = False) -> str:
    """Train (or resume, or skip) the run described by ``plan``; returns what happened
    (:func:`copier_run.lifecycle.run_once`: one process per run, refusals before any write)."""
    p = plan.paths

    def judge(locked: bool) -> tuple[Decision, str | None]:
        d = inspect(plan)
        done = f"complete: {p.csv} already has all {plan.iterations} iterations; skipping" if d.kind == "complete" else None
        return d, done

    return run_once(p.csv.with_suffix(""), plan.cfg.results_dir, judge, lambda d: train(plan, d),
                    multirun=multirun, quiet=plan.cfg.quiet)


class WriteFailed(RunError):
    """A write to the run's own files failed (a full disk, a quota): not bad input, so exit 1."""

    exit_code = 1

    def __init__(self, message: str, errno_: int | None = None):
        super().__init__(message)
        self.errno = errno_


@contextmanager
def writing(path):
    """Turn an OSError of the writes inside into a WriteFailed naming ``path`` (a failed
    ``write()`` names no file itself)."""
    try:
        yield
    except OSError as exc:
        raise WriteFailed(f"cannot write {exc.filename or path}: {exc.strerror or exc}", exc.errno) from None


def mark(plan: Plan, meta: dict | None, **fields) -> bool:
    """Best effort: record ``fields`` (a final status) in the run's metadata; False if that failed.

    ``meta`` is this launch's metadata; None before it was written, when the previous launch's
    file (if it is a JSON object) is updated instead.
    """
    if meta is None:
        try:
            meta = json.loads(plan.paths.meta.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False
        if not isinstance(meta, dict):
            return False
    meta.update(fields)
    try:
        write_json(plan.paths.meta, meta)
    except OSError:  # the disk that failed the run may fail this write too
        return False
    return True


def train(plan: Plan, decision: Decision) -> str:
    cfg, p = plan.cfg, plan.paths
    with Signals() as signals:
        th.set_num_threads(cfg.torch_threads)
        start, wall0, started = decision.keep, 0.0, datetime.now(timezone.utc).isoformat()
        it = last_ckpt = start
        meta = None  # this launch's metadata, once written
        try:
            agents = build_agents(plan)
            timing = {"rollout": 0.0, "buffer": 0.0, "exchange": 0.0, "update": 0.0, "aux_loss": 0.0, "diagnostics": 0.0,
                      "evaluation": 0.0, "checkpoint": 0.0}
            eval_steps = 0
            if decision.ckpt is not None:
                # Loaded in full before anything on disk changes: a checkpoint that cannot be
                # loaded is refused (DamagedError) with the CSV and metadata as they were.
                saved = checkpoint.load(decision.ckpt, agents)
                start, wall0, started = saved["iteration"], saved["run"]["wall"], saved["run"]["started"]
                timing, eval_steps = saved["run"]["timing"], saved["run"]["eval_steps"]
            it, last_ckpt = start, start
            if decision.note and not cfg.quiet:
                for line in decision.note.split("\n"):
                    say(f"copier-run: {line}")
            with signals.critical():
                with writing(p.csv):
                    apply(plan, decision)
                with writing(p.config):
                    write_text(p.config, OmegaConf.to_yaml(config_dict(cfg)))
                with writing(p.meta):
                    new = {**metadata_dict(), "started": started, "status": "running", "iterations": plan.iterations,
                           "torch_threads": th.get_num_threads()}
                    write_json(p.meta, new)
                    meta = new
                with writing(p.csv):
                    log = CsvLog(p.csv)
            with writing(tblog.folder(p.csv)):
                tb = tblog.open_log(plan, agents)
            if not cfg.quiet:
                how = (f"all {start} iterations are on disk; finishing" if start == plan.iterations
                       else f"resuming at iteration {start + 1}" if start else "starting")
                say(f"copier-run: {how}; writing {p.csv}")
            progress = Progress(plan.iterations, start, cfg.quiet)
            t0 = time.perf_counter() - wall0
            try:
                for it in range(start + 1, plan.iterations + 1):
                    rows, returns = iteration(plan, agents, it, timing)
                    eval_steps += sum(r.pop("_eval_steps", 0) for r in rows)
                    wall = time.perf_counter() - t0
                    for r in rows:
                        r["wall_time_s"] = round(wall, 3)
                    with signals.critical(), writing(p.csv):
                        log.append(rows)
                    with writing(tblog.folder(p.csv)):
                        tb.write(rows)
                    total = rows[0]["total_timesteps"]
                    progress.update(it, plan.iterations, total, returns, total / max(wall, 1e-9), bool(returns))
                    if it % cfg.checkpoint_every == 0 or it == plan.iterations:
                        tc = time.perf_counter()
                        with signals.critical(), writing(p.ckpt):
                            checkpoint.save(p.ckpt, it, agents, {"wall": wall, "started": started, "timing": timing, "eval_steps": eval_steps})
                            last_ckpt = it
                        timing["checkpoint"] += time.perf_counter() - tc
            finally:
                progress.close()
                tb.close()
            wall = time.perf_counter() - t0
            total = sum(a.learner.model.num_timesteps for a in agents)
            meta.update(
                status="complete", finished=datetime.now(timezone.utc).isoformat(), wall_time_s=round(wall, 3),
                train_timesteps=total, eval_timesteps=eval_steps, steps_per_s=round(total / wall, 1),
                timing_s={k: round(v, 3) for k, v in timing.items()},
            )
        except Interrupted as exc:
            exc.iteration, exc.resume_from = max(it, start + 1), last_ckpt
            mark(plan, meta, status="interrupted", interrupted=datetime.now(timezone.utc).isoformat(), signal=exc.name,
                 interrupted_at_iteration=exc.iteration, resume_from_iteration=exc.resume_from)
            raise
        except WriteFailed as exc:
            marked = mark(plan, meta, status="failed", failed=datetime.now(timezone.utc).isoformat(), error=str(exc),
                          failed_at_iteration=max(it, start + 1))
            then = f"resume from the checkpoint at iteration {last_ckpt}" if last_ckpt else "start it again (no checkpoint yet)"
            status = f"{p.meta.name} is marked failed" if marked else f"{p.meta.name} could not be marked failed either"
            fix = "free space" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else "fix that"
            raise WriteFailed(f"{exc}; {status}; {fix} and rerun the same command to {then}", exc.errno) from None
        except Exception:  # a bug or a failing library: never leave this launch's run marked running
            if meta is not None:
                mark(plan, meta, status="failed", failed=datetime.now(timezone.utc).isoformat())
            raise
        try:
            with signals.critical(), writing(p.meta):  # outside the handlers: a stop now finds the run complete
                write_json(p.meta, meta)
        except WriteFailed as exc:
            raise WriteFailed(f"{exc}; every row and the final checkpoint are on disk: free space and rerun the "
                              "same command to finish it", exc.errno) from None
    if not cfg.quiet:
        say(f"done: {total} env steps in {wall:.1f} s ({total / wall:.0f} steps/s); results in {p.csv}")
    return "done"


def iteration(plan: Plan, agents: list[Agent], it: int, timing: dict) -> tuple[list[dict], dict]:
    """One pass of Algorithm 1: sample, exchange, update, evaluate; returns the CSV rows."""
    cfg = plan.cfg
    lam = lam_at(cfg, it, plan.iterations)
    tick = time.perf_counter()
    rollouts = {}
    for a in agents:  # Run pi^A on M^A, pi^B on M^B, ...
        actor = NumpyActor(a.learner.policy)
        rollouts[a.name] = a.collector.collect(a.learner.model.n_steps, lambda full, rng, _a=actor, _in=a.inputs: _a.act(_in(full), rng))
    timing["rollout"] += time.perf_counter() - tick

    tick = time.perf_counter()
    for a in agents:
        to_buffer(a.learner, rollouts[a.name], a.inputs)
    timing["buffer"] += time.perf_counter() - tick

    tick = time.perf_counter()
    per_view = plan.cfg.method.value in ("copier", "single")
    sides = [exchange.Side(a.name, a.learner, a.inputs, rollouts[a.name]) for a in agents] if per_view else []
    targets, teacher = exchange.exchange(plan.exchange, sides, cfg.exchange.loss.value)
    for a in agents:
        a.learner.aux.set(targets.get(a.name), lam)
    timing["exchange"] += time.perf_counter() - tick

    tick = time.perf_counter()
    aux0 = sum(a.learner.aux.seconds for a in agents)
    for a in agents:  # UPDATE: the learner's own gradient steps, aux loss included
        m = a.learner.model
        m._update_current_progress_remaining(m.num_timesteps, a.spec.budget)
        m.train()
    aux = sum(a.learner.aux.seconds for a in agents) - aux0
    timing["aux_loss"] = timing.get("aux_loss", 0.0) + aux
    timing["update"] += time.perf_counter() - tick - aux

    # Diagnostics describe the policies after this iteration's update (as return_mean does), on the
    # states they visited in this iteration, so the last row's KL is the final policies' KL.
    tick = time.perf_counter()
    diag = view_diagnostics(plan, sides)
    timing["diagnostics"] = timing.get("diagnostics", 0.0) + time.perf_counter() - tick

    tick = time.perf_counter()
    evaluated = it % cfg.eval_every == 0 or it == plan.iterations
    total = sum(a.learner.model.num_timesteps for a in agents)
    rows, returns = [], {}
    for a in agents:
        hist = a.learner.aux.history
        train_ret = float(np.mean(rollouts[a.name].episode_returns)) if rollouts[a.name].episode_returns else float("nan")
        actor = NumpyActor(a.learner.policy) if evaluated else None
        for label, inputs in a.eval_inputs:
            ev = {"return_mean": float("nan"), "return_std": float("nan"),
                  "stoch_return_mean": float("nan"), "stoch_return_std": float("nan")}
            steps = 0
            if evaluated:
                # Both metrics on the same episode seeds: greedy (ours) and sampled actions (what
                # the policy does in training, the closest to garage's reported return). The
                # sampling RNG is the evaluation's own, so training RNGs are left alone.
                for prefix, deterministic in (("", True), ("stoch_", False)):
                    rng = np.random.default_rng(EVAL_SEED + it)

                    def act(o, _a=actor, _in=inputs, _rng=rng, _det=deterministic):
                        return _a.act(_in(o), _rng, deterministic=_det)

                    rets, n = evaluate(a.eval_envs, act, cfg.eval_episodes, EVAL_SEED, plan.action_space)
                    ev[f"{prefix}return_mean"], ev[f"{prefix}return_std"] = float(np.mean(rets)), float(np.std(rets))
                    steps += n
                returns[label] = ev["return_mean"]
            d = diag.get(label, {})
            rows.append({
                "iteration": it, "view": label, "timesteps": a.learner.model.num_timesteps, "total_timesteps": total,
                **ev, "train_return_mean": train_ret,
                "kl": d.get("kl", float("nan")), "aux_loss": float(np.mean(hist)) if hist else float("nan"),
                "lam": lam if a.learner.aux.targets is not None else 0.0,
                "teacher": teacher if (teacher and label != teacher and a.learner.aux.targets is not None) else "",
                "entropy": d.get("entropy", float("nan")), "agreement": d.get("agreement", float("nan")),
                "theorem2_bound": d.get("bound", float("nan")), "wall_time_s": 0.0, "_eval_steps": steps,
            })
    timing["evaluation"] += time.perf_counter() - tick
    return rows, returns


def view_diagnostics(plan: Plan, sides: list[exchange.Side]) -> dict[str, dict]:
    """KL to partners, entropy, agreement and the Theorem 2 bound for each per-view policy."""
    out = {}
    discrete = isinstance(plan.action_space, gym.spaces.Discrete)
    for j, me in enumerate(sides):
        full = me.rollout.flat_full_obs()
        partners = [p for p in sides if p is not me]
        d = {"entropy": diagnostics.entropy(me, full)}
        if partners:
            d["kl"] = diagnostics.mean_kl(me, partners, full)
            if discrete:  # Theorem 2 with the next view (cyclically) as the partner
                partner = sides[(j + 1) % len(sides)]
                a_me, a_p = diagnostics.greedy_actions(me, full), diagnostics.greedy_actions(partner, full)
                k = plan.action_space.n
                n_b, n_both = diagnostics.agreement_counts(a_me, a_p, k)
                bits = plan.cfg.diagnostics.policy_bits
                bits_me = bits if bits is not None else 32 * learners.param_count(me.learner.policy)
                bits_p = bits if bits is not None else 32 * learners.param_count(partner.learner.policy)
                d["agreement"] = float(np.mean(a_me == a_p))
                d["bound"] = diagnostics.theorem2_bound(n_b, n_both, k, bits_me, bits_p, plan.cfg.diagnostics.sigma)
        out[me.name] = d
    return out
