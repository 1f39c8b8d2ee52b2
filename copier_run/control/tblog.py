"""TensorBoard event files beside a run's CSV (``logger=tensorboard``; off by default).

``<stem>.tb/<folder>/`` (``stem`` = the CSV path without ``.csv``) holds, per policy (``A``, ``B``,
…, ``union`` or ``full``), the SB3 model's own training scalars (``train/...``, written through
``model.logger``) and, per row view, the CSV's per-iteration columns as ``copier/<column>``. Every
scalar's step is the env steps that row's policy has been trained on (the CSV's ``timesteps``). A
policy and a view of the same name share one folder and one writer (union's rows go to ``A``, ``B``).

On resume the writers reopen the same folders with ``purge_step`` one past the restored step count,
so TensorBoard hides the events written after the checkpoint that the resumed run writes again.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat

#: the CSV columns written as ``copier/<column>`` scalars (NaN values are skipped)
COLUMNS = ("return_mean", "stoch_return_mean", "train_return_mean", "kl", "aux_loss", "lam", "entropy", "agreement", "theorem2_bound", "wall_time_s")
TAG = "copier/"


def folder(csv: Path) -> Path:
    """The run's TensorBoard folder: ``seed_0.csv`` -> ``seed_0.tb``."""
    return csv.with_suffix(".tb")


def remove(csv: Path) -> None:
    shutil.rmtree(folder(csv), ignore_errors=True)


class _Format(TensorBoardOutputFormat):
    """SB3's TensorBoard output on a writer made here (to pass ``purge_step`` and to share it)."""

    def __init__(self, writer):
        self.writer = writer
        self._is_closed = False


class NullLog:
    """``logger=csv``: nothing beyond the CSV."""

    def write(self, rows: list[dict]) -> None:
        pass

    def close(self) -> None:
        pass


class TensorBoardLog:
    """The SB3 loggers of ``agents`` and the per-view writers of a run's ``.tb`` folder."""

    def __init__(self, root: Path, agents):
        from torch.utils.tensorboard import SummaryWriter

        self.root, self.agents, self.writers = root, list(agents), {}
        for a in self.agents:
            model = a.learner.model
            purge = model.num_timesteps + 1 if model.num_timesteps > 0 else None  # resumed: hide stale steps
            for name in [a.name, *(label for label, _ in a.eval_inputs)]:
                if name not in self.writers:
                    self.writers[name] = SummaryWriter(log_dir=str(root / name), purge_step=purge)
            model.set_logger(Logger(str(root / a.name), [_Format(self.writers[a.name])]))

    def write(self, rows: list[dict]) -> None:
        """One iteration: dump each model's training scalars, then the rows' columns."""
        for a in self.agents:  # the runner calls train() itself, so SB3's learn() never dumps
            a.learner.model.logger.dump(a.learner.model.num_timesteps)
        for r in rows:
            w = self.writers[r["view"]]
            for c in COLUMNS:
                v = float(r[c])
                if not math.isnan(v):
                    w.add_scalar(TAG + c, v, int(r["timesteps"]))
        for w in self.writers.values():
            w.flush()

    def close(self) -> None:
        for w in self.writers.values():
            w.close()


def open_log(plan, agents):
    """The run's TensorBoard log for ``cfg.logger=tensorboard``, else a log that writes nothing."""
    if plan.cfg.logger.value != "tensorboard":
        return NullLog()
    return TensorBoardLog(folder(plan.paths.csv), agents)
