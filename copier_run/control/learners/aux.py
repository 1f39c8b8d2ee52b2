"""The CoPiEr auxiliary loss, composed into any SB3 on-policy learner's own gradient steps.

Algorithm 3 of the paper minimises  L(pi) = L_RL(pi) + lam * C(pi, targets).  SB3's ``train()``
methods (PPO, A2C, and our VPG) all do ``optimizer.zero_grad(); loss.backward(); clip; step()``
once per gradient step. :class:`AuxOptimizer` wraps the policy's optimizer and, in ``zero_grad``,
back-propagates ``lam * C`` on a minibatch of targets; the RL loss's ``backward`` then accumulates
onto it, so the clipped step is the step of the joint loss, and SB3's loops stay untouched.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch as th
from stable_baselines3.common.distributions import CategoricalDistribution, DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy
from torch.distributions import Categorical, Normal, kl_divergence


def dist_params(policy: ActorCriticPolicy, obs: th.Tensor) -> tuple[th.Tensor, ...]:
    """The parameters of pi(.|obs): (logits,) for discrete actions, (mean, std) for continuous."""
    dist = policy.get_distribution(obs)
    if isinstance(dist, CategoricalDistribution):
        return (dist.distribution.logits,)
    if isinstance(dist, DiagGaussianDistribution):
        return (dist.distribution.loc, dist.distribution.scale)
    raise TypeError(f"unsupported action distribution {type(dist).__name__}")


def _torch_dist(params: tuple[th.Tensor, ...]):
    return Categorical(logits=params[0]) if len(params) == 1 else Normal(params[0], params[1])


def kl(p: tuple[th.Tensor, ...], q: tuple[th.Tensor, ...]) -> th.Tensor:
    """Per-state KL(p || q) between two batches of action distributions of the same family."""
    d = kl_divergence(_torch_dist(p), _torch_dist(q))
    return d if len(p) == 1 else d.sum(-1)


def log_prob(policy: ActorCriticPolicy, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
    dist = policy.get_distribution(obs)
    if isinstance(dist, CategoricalDistribution):
        actions = actions.long().reshape(-1)
    return dist.log_prob(actions)


@dataclass
class Targets:
    """What one policy is pulled towards in this iteration.

    ``obs``: the policy's own view of the states (N, d). Either ``partners`` (for KL: each partner's
    distribution parameters on the same states, detached) or ``actions`` (for behaviour cloning: the
    action to imitate in each state).
    """

    obs: th.Tensor
    partners: list[tuple[th.Tensor, ...]] | None = None
    actions: th.Tensor | None = None

    def __len__(self) -> int:
        return len(self.obs)


class AuxiliaryLoss:
    """C(pi, targets): mean KL(partner || pi) over partners and states, or NLL of target actions.

    :param policy: the SB3 policy being trained
    :param minibatch: states per gradient step (None: all targets every step)
    :param seed: seed of the minibatch sampler (its state is checkpointed)
    """

    def __init__(self, policy: ActorCriticPolicy, minibatch: int | None, seed: int):
        self.policy = policy
        self.minibatch = minibatch
        self.rng = np.random.default_rng(seed)
        self.targets: Targets | None = None
        self.lam = 0.0
        self.history: list[float] = []  # C of every gradient step since the last set()
        self.seconds = 0.0  # time spent computing C and its gradient (for the benchmark)

    def set(self, targets: Targets | None, lam: float) -> None:
        self.targets = targets if targets is not None and len(targets) > 0 else None
        self.lam = lam
        self.history = []

    @property
    def active(self) -> bool:
        return self.targets is not None and self.lam > 0

    def value(self, targets: Targets) -> th.Tensor:
        if targets.partners is not None:
            own = dist_params(self.policy, targets.obs)
            return th.stack([kl(p, own).mean() for p in targets.partners]).mean()
        return -log_prob(self.policy, targets.obs, targets.actions).mean()

    def sample(self) -> Targets:
        t = self.targets
        if self.minibatch is None or self.minibatch >= len(t):
            return t
        idx = th.as_tensor(self.rng.choice(len(t), size=self.minibatch, replace=False))
        return Targets(
            t.obs[idx],
            None if t.partners is None else [tuple(x[idx] for x in p) for p in t.partners],
            None if t.actions is None else t.actions[idx],
        )

    def backward(self) -> None:
        tick = time.perf_counter()
        c = self.value(self.sample())
        (self.lam * c).backward()
        self.history.append(float(c.detach()))
        self.seconds += time.perf_counter() - tick


class AuxOptimizer:
    """A torch optimizer whose ``zero_grad`` leaves lam * grad C in place of zeros.

    Every other attribute (``step``, ``param_groups``, ``state_dict``...) is the wrapped optimizer's,
    so SB3's learning-rate schedule and save/load see the original.
    """

    def __init__(self, optimizer: th.optim.Optimizer, aux: AuxiliaryLoss):
        self.optimizer = optimizer
        self.aux = aux

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.optimizer.zero_grad(set_to_none=set_to_none)
        if self.aux.active:
            self.aux.backward()

    def __getattr__(self, name: str):
        return getattr(self.optimizer, name)


def attach(policy: ActorCriticPolicy, minibatch: int | None, seed: int) -> AuxiliaryLoss:
    """Wrap ``policy.optimizer`` so that its learner's updates include the auxiliary loss."""
    aux = AuxiliaryLoss(policy, minibatch, seed)
    if isinstance(policy.optimizer, AuxOptimizer):
        policy.optimizer = policy.optimizer.optimizer
    policy.optimizer = AuxOptimizer(policy.optimizer, aux)
    return aux
