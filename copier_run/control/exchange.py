"""EXCHANGE: from this iteration's rollouts of every view to each view's auxiliary targets.

- ``interactive`` (Algorithms 4-5, shared action space): the states each policy visited are mapped
  to every other view; the partners' action distributions there are the targets (KL), or their most
  likely actions (BC, every partner's). Every direction, every iteration.
- ``trajectory`` (Algorithm 2, general case): the view whose sampled return is highest this round
  hands its mapped trajectories, with its actions, to every other view as demonstrations (BC).
- ``none``: no targets.

Functions of rollouts and policies only; they do not train anything.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch as th

from copier_run.control.learners import Learner
from copier_run.control.learners.aux import Targets, dist_params
from copier_run.control.rollout import Rollout


@dataclass
class Side:
    """One view's part in an exchange: its learner, its input map and this round's rollout."""

    name: str
    learner: Learner
    inputs: object  # ViewInput: full states -> this view's observations
    rollout: Rollout


def _own_obs(side: Side) -> th.Tensor:
    return th.as_tensor(side.inputs(side.rollout.flat_full_obs()), dtype=th.float32)


def interactive(sides: list[Side], loss: str) -> dict[str, Targets]:
    """For each view: its own states, labelled by every other view's policy there."""
    out = {}
    for me in sides:
        full = me.rollout.flat_full_obs()
        partners = [p for p in sides if p is not me]
        with th.inference_mode():
            labels = [dist_params(p.learner.policy, th.as_tensor(p.inputs(full), dtype=th.float32)) for p in partners]
        labels = [tuple(x.clone() for x in lab) for lab in labels]  # leave inference mode
        obs = _own_obs(me)
        if loss == "kl":
            out[me.name] = Targets(obs, partners=labels)
        else:  # bc: imitate every partner's most likely action (each state once per partner)
            acts = [lab[0].argmax(-1) if len(lab) == 1 else lab[0] for lab in labels]
            out[me.name] = Targets(th.cat([obs] * len(acts)), actions=th.cat(acts))
    return out


def sampled_return(rollout: Rollout) -> float:
    """eta-hat of Algorithm 2: mean return of the episodes completed in this rollout (NaN if none)."""
    return float(np.mean(rollout.episode_returns)) if rollout.episode_returns else float("nan")


def teacher(sides: list[Side]) -> Side | None:
    """The view whose sampled return is strictly the highest; None on a tie or with no episodes."""
    scores = [sampled_return(s.rollout) for s in sides]
    if any(np.isnan(scores)):
        return None
    best = int(np.argmax(scores))
    if sum(np.isclose(scores, scores[best])) > 1:
        return None
    return sides[best]


def trajectory(sides: list[Side], loss: str) -> tuple[dict[str, Targets], str | None]:
    """Demonstrations for every view but the best; returns them and the teacher's name."""
    best = teacher(sides)
    if best is None:
        return {}, None
    full = best.rollout.flat_full_obs()
    actions = th.as_tensor(best.rollout.flat_actions())
    out = {}
    for s in sides:
        if s is best:
            continue
        obs = th.as_tensor(s.inputs(full), dtype=th.float32)
        if loss == "kl":
            with th.inference_mode():
                lab = dist_params(best.learner.policy, th.as_tensor(best.inputs(full), dtype=th.float32))
            out[s.name] = Targets(obs, partners=[tuple(x.clone() for x in lab)])
        else:
            out[s.name] = Targets(obs, actions=actions.float() if not s.learner.discrete else actions)
    return out, best.name


def exchange(mode: str, sides: list[Side], loss: str) -> tuple[dict[str, Targets], str | None]:
    if mode == "interactive":
        return interactive(sides, loss), None
    if mode == "trajectory":
        return trajectory(sides, loss)
    return {}, None
