"""Graph view of minimum vertex cover: S2V-DQN (Khalil et al. 2017) trained with demonstrations as in DQfD
(Hester et al. 2018).

MDP (CoPiEr, Section 3).  State: the graph with a partial cover S, represented as the residual graph (only the
edges not yet covered take part in message passing) plus a per-vertex "in S" flag.  Action: a *candidate*, i.e. a
vertex not in S with at least one uncovered edge.  Reward: ``-reward_scale`` per added vertex (default 1.0, the
paper's -1, unscaled so that the DQfD margin ``margin`` is measured in vertices).  The episode ends when every edge
is covered; a graph without edges has the empty cover and no steps.

Q-network (structure2vec, T rounds, embedding dim p; plain torch; messages by torch.sparse.mm with the residual
graph's adjacency as a sparse COO matrix, never a dense n x n one; several states batch as one block-diagonal
matrix)::

    mu_v^{t+1} = relu(theta1 x_v + theta2 sum_{u in N(v)} w mu_u^t + theta3 sum_{u in N(v)} relu(theta4 w))
    Q(s, v)    = theta5^T relu([theta6 sum_u mu_u^T, theta7 mu_v^T])

with x_v = [v in S] (theta1 has a bias, which plays the constant feature).  The edge weight w is 1 in the paper;
here the default ``msg_scale="mean_degree"`` uses w = 1 / (mean degree of the input graph), because with w = 1 and
no normalisation the T = 5 rounds of sums can grow like deg^5 (75^5, about 2e9, on ER(500, 0.15)), whereas dividing
by the mean degree keeps embeddings O(1) at any density while keeping the *relative* (residual) degree information.
``msg_scale="unit"`` gives the paper's w = 1.

Demonstrations.  A cover is turned into a vertex order by residual degree (:func:`demonstration_order`: repeatedly
add the cover vertex with the most uncovered edges, ties to the smaller label; vertices left with no uncovered edge
are redundant and dropped).  (a) :meth:`S2VLearner.pretrain` does behaviour cloning on those (state, action) pairs
(cross-entropy of a softmax of Q over the candidates).  (b) During :meth:`S2VLearner.train` the demonstration
transitions stay in their own buffer; every update draws a batch from the agent's replay and one from the
demonstrations, and minimises the n-step TD loss on both plus ``lambda_demo(k) * J_E`` on the demonstrations, with
the large-margin loss J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E) (l = margin for a != a_E, 0 for a_E) and
lambda_demo(k) = demo_c / (1 + k * demo_decay), k given by the caller (the co-training round).  The TD loss is
the Huber loss of DQN; gradients are clipped to norm ``grad_clip`` (10; our choice, not from the papers).
"""

from __future__ import annotations

import copy
from collections import deque
from dataclasses import asdict, dataclass
from typing import Iterable

import networkx as nx
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


@dataclass
class S2VConfig:
    """Hyperparameters.  lr, batch_size, n_step, target_every, eps_* are the original S2V-DQN code's values."""

    embed_dim: int = 64
    rounds: int = 5  # T, structure2vec message-passing rounds
    msg_scale: str = "mean_degree"  # edge weight w: "mean_degree" (1 / mean degree) or "unit" (w = 1)
    lr: float = 1e-4
    batch_size: int = 64  # agent transitions per update
    demo_batch_size: int = 32  # demonstration transitions per update (when there are demonstrations)
    n_step: int = 5
    gamma: float = 1.0
    target_every: int = 1000  # gradient updates between target-network refreshes
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_steps: int = 20000  # environment steps over which epsilon decays linearly
    buffer_size: int = 50000  # agent replay capacity (transitions); demonstrations are kept apart, unbounded
    learn_start: int = 64  # agent transitions needed before updates use the agent replay
    margin: float = 0.8  # DQfD large-margin l(a_E, a) for a != a_E
    demo_c: float = 0.2  # lambda_demo(k) = demo_c / (1 + k * demo_decay)
    demo_decay: float = 0.05
    reward_scale: float = 1.0  # reward per added vertex is -reward_scale
    bc_lr: float = 1e-3  # learning rate of behaviour-cloning pretraining (its own Adam)
    grad_clip: float = 10.0  # max gradient norm per update (0 = off)
    seed: int = 0


# ------------------------------------------------------------------------------------------- graphs and states


@dataclass(frozen=True)
class GraphInstance:
    """A graph prepared for the network: vertices relabelled 0..n-1 in sorted label order.

    ``src``/``dst`` hold every edge in both directions (a self-loop once), sorted by (dst, src) so that a batch's
    sparse adjacency is coalesced by construction; ``weight`` is the message weight w.
    """

    nodes: np.ndarray
    src: np.ndarray
    dst: np.ndarray
    weight: float

    @property
    def n(self) -> int:
        return len(self.nodes)


def prepare(G: nx.Graph, msg_scale: str = "mean_degree") -> GraphInstance:
    """Turn a networkx graph with integer vertices into a :class:`GraphInstance`."""
    nodes = np.array(sorted(G.nodes()), dtype=np.int64)
    index = {int(v): i for i, v in enumerate(nodes)}
    edges = np.array([(index[u], index[v]) for u, v in G.edges()], dtype=np.int64).reshape(-1, 2)
    loops = edges[:, 0] == edges[:, 1]
    plain = edges[~loops]
    src = np.concatenate([plain[:, 0], plain[:, 1], edges[loops, 0]])
    dst = np.concatenate([plain[:, 1], plain[:, 0], edges[loops, 1]])
    by_row = np.lexsort((src, dst))
    src, dst = src[by_row], dst[by_row]
    if msg_scale == "unit":
        weight = 1.0
    elif msg_scale == "mean_degree":
        weight = 1.0 / max(1.0, len(src) / max(1, len(nodes)))
    else:
        raise ValueError(f"msg_scale must be 'mean_degree' or 'unit', not {msg_scale!r}")
    return GraphInstance(nodes, src, dst, weight)


def residual_degree(inst: GraphInstance, in_cover: np.ndarray) -> np.ndarray:
    """Number of uncovered edges at each vertex (0 for vertices in the cover)."""
    unc = ~(in_cover[inst.src] | in_cover[inst.dst])
    return np.bincount(inst.src[unc], minlength=inst.n)


@dataclass
class Batch:
    """Several states as one block-diagonal graph (vertex i of state g sits at ``offsets[g] + i``)."""

    x: torch.Tensor  # (N, 1) in-cover flag
    adj: torch.Tensor  # (N, N) sparse COO: adj[v, u] = w for each uncovered edge u -> v (block diagonal)
    deg: torch.Tensor  # (N, 1) residual degree (number of uncovered edges)
    w: torch.Tensor  # (N, 1) message weight w of the vertex's graph
    graph_index: torch.Tensor  # (N,) state of each vertex
    candidate: torch.Tensor  # (N,) bool: valid action
    offsets: np.ndarray
    sizes: np.ndarray

    @property
    def num_graphs(self) -> int:
        return len(self.sizes)


def make_batch(states: list[tuple[GraphInstance, np.ndarray]]) -> Batch:
    """Batch states given as (instance, boolean in-cover mask over its vertices)."""
    sizes = np.array([inst.n for inst, _ in states], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    xs, srcs, dsts, vals, degs, ws = [], [], [], [], [], []
    for (inst, mask), off in zip(states, offsets):
        unc = ~(mask[inst.src] | mask[inst.dst])
        s, d = inst.src[unc], inst.dst[unc]
        srcs.append(s + off)
        dsts.append(d + off)
        vals.append(np.full(len(s), inst.weight, dtype=np.float32))
        degs.append(np.bincount(s, minlength=inst.n))
        ws.append(np.full(inst.n, inst.weight, dtype=np.float32))
        xs.append(mask.astype(np.float32))
    deg = torch.from_numpy(np.concatenate(degs).astype(np.float32)).unsqueeze(1)
    N = int(sizes.sum())
    # rows (dst) sorted within each graph and graphs in offset order: indices are sorted and unique, i.e. coalesced
    index = torch.from_numpy(np.stack([np.concatenate(dsts), np.concatenate(srcs)]))
    adj = torch.sparse_coo_tensor(
        index, torch.from_numpy(np.concatenate(vals)), (N, N), is_coalesced=True, check_invariants=False
    )
    return Batch(
        x=torch.from_numpy(np.concatenate(xs)).unsqueeze(1),
        adj=adj,
        deg=deg,
        w=torch.from_numpy(np.concatenate(ws)).unsqueeze(1),
        graph_index=torch.from_numpy(np.repeat(np.arange(len(states)), sizes)),
        candidate=deg.squeeze(1) > 0,
        offsets=offsets,
        sizes=sizes,
    )


def aggregate(b: Batch, mu: torch.Tensor) -> torch.Tensor:
    """Sparse message passing: out[v] = sum over uncovered edges (u -> v) of w mu[u], i.e. w A @ mu, A sparse.

    (torch.sparse.mm was about 4x faster than gather + index_add_ here, forward and backward.)
    """
    return torch.sparse.mm(b.adj, mu)


# ---------------------------------------------------------------------------------------------------- network


class S2VNet(nn.Module):
    """structure2vec Q-network; ``forward(batch)`` returns Q(s, v) for every vertex of every state in the batch."""

    def __init__(self, embed_dim: int = 64, rounds: int = 5):
        super().__init__()
        p = embed_dim
        self.rounds = rounds
        self.theta1 = nn.Linear(1, p)  # node feature (in cover) plus bias
        self.theta2 = nn.Linear(p, p, bias=False)  # neighbours' embeddings
        self.theta3 = nn.Linear(p, p, bias=False)  # edge-weight term
        self.theta4 = nn.Linear(1, p, bias=False)
        self.theta5 = nn.Linear(2 * p, 1)
        self.theta6 = nn.Linear(p, p, bias=False)  # pooled graph embedding
        self.theta7 = nn.Linear(p, p, bias=False)  # the action vertex's embedding

    def embed(self, b: Batch) -> torch.Tensor:
        # w is the same on every edge of a graph, so sum_{u in N(v)} relu(theta4 w) = deg_v relu(theta4 w_v); it
        # does not change between rounds, so it is computed once.
        edge_term = self.theta3(b.deg * F.relu(self.theta4(b.w)))
        node_term = self.theta1(b.x)
        mu = torch.zeros(b.x.shape[0], self.theta2.in_features)
        for _ in range(self.rounds):
            mu = F.relu(node_term + self.theta2(aggregate(b, mu)) + edge_term)
        return mu

    def forward(self, b: Batch) -> torch.Tensor:
        mu = self.embed(b)
        pooled = torch.zeros(b.num_graphs, mu.shape[1]).index_add_(0, b.graph_index, mu)
        h = torch.cat([self.theta6(pooled)[b.graph_index], self.theta7(mu)], dim=1)
        return self.theta5(F.relu(h)).squeeze(1)


def padded(values: torch.Tensor, b: Batch, fill: float = float("-inf")) -> torch.Tensor:
    """(num_graphs, max size) view of per-vertex values with ``fill`` at non-candidates and padding."""
    out = torch.full((b.num_graphs, int(b.sizes.max())), fill, dtype=values.dtype)
    local = torch.arange(len(values)) - torch.from_numpy(b.offsets)[b.graph_index]
    vals = torch.where(b.candidate, values, torch.full_like(values, fill))
    return out.index_put((b.graph_index, local), vals)


# -------------------------------------------------------------------------------------------- the pure pieces


def large_margin_loss(q: torch.Tensor, valid: torch.Tensor, expert: torch.Tensor, margin: float) -> torch.Tensor:
    """DQfD supervised loss per state: max_{a valid} [Q(s, a) + l(a_E, a)] - Q(s, a_E), l = margin off a_E, 0 on it.

    q: (B, A) Q-values; valid: (B, A) bool; expert: (B,) index of a_E (must be valid).  Returns (B,).
    """
    bonus = torch.full_like(q, margin)
    bonus[torch.arange(len(expert)), expert] = 0.0
    shifted = torch.where(valid, q + bonus, torch.full_like(q, float("-inf")))
    return shifted.max(dim=1).values - q[torch.arange(len(expert)), expert]


def n_step_returns(rewards: list[float], n: int, gamma: float, terminal: bool = True) -> list[tuple[float, int | None]]:
    """n-step returns of one episode: for each step t, (sum_{i<h} gamma^i r_{t+i}, bootstrap index or None).

    h = min(n, T - t).  The target is R_t + gamma^n max_a Q(s_{t+n}, a) when the bootstrap index t + n is given.
    With ``terminal`` the state after the last reward ends the episode (no bootstrap past it); without it (an
    episode cut short) only the steps t with t + n <= T are returned, each bootstrapping from s_{t+n}.
    """
    T = len(rewards)
    out = []
    for t in range(T):
        if not terminal and t + n > T:
            break
        h = min(n, T - t)
        ret = sum(gamma**i * rewards[t + i] for i in range(h))
        boot = t + n if (t + n < T or (not terminal and t + n == T)) else None
        out.append((ret, boot))
    return out


def demonstration_order(G: nx.Graph, cover: Iterable[int]) -> list[int]:
    """A cover as a vertex order: repeatedly the cover vertex with the most uncovered edges (ties: smaller label).

    Stops when every edge is covered, so redundant cover vertices are dropped.  Raises ValueError if ``cover``
    contains a vertex not in G or leaves an edge uncovered.
    """
    cover = set(int(v) for v in cover)
    missing = cover - set(G.nodes())
    if missing:
        raise ValueError(f"cover vertices not in the graph: {sorted(missing)[:5]}")
    for u, v in G.edges():
        if u not in cover and v not in cover:
            raise ValueError(f"not a vertex cover: edge ({u}, {v}) is uncovered")
    inst = prepare(G)
    mask = np.zeros(inst.n, dtype=bool)
    in_cover = np.isin(inst.nodes, np.array(sorted(cover), dtype=np.int64))
    order = []
    while True:
        deg = residual_degree(inst, mask)
        deg[~in_cover] = -1
        best = int(np.argmax(deg))  # first maximum = smallest label, since nodes are sorted
        if deg[best] <= 0:
            return order
        order.append(int(inst.nodes[best]))
        mask[best] = True


@torch.no_grad()
def greedy_cover(net: S2VNet, G: nx.Graph, msg_scale: str = "mean_degree") -> list[int]:
    """Greedy policy: add argmax_v Q(s, v) over the candidates until every edge is covered.

    One forward pass per added vertex, scoring all vertices at once.  Returns the added vertex labels in order (the
    cover is their set; empty for a graph without edges).  ``msg_scale`` must match the net's training.
    """
    inst = prepare(G, msg_scale)
    mask = np.zeros(inst.n, dtype=bool)
    order = []
    while True:
        if not (residual_degree(inst, mask) > 0).any():
            return [int(inst.nodes[i]) for i in order]
        b = make_batch([(inst, mask)])
        q = net(b).masked_fill(~b.candidate, float("-inf"))
        a = int(torch.argmax(q))
        order.append(a)
        mask[a] = True


# ---------------------------------------------------------------------------------------------------- learner


@dataclass
class _Transition:
    inst: GraphInstance
    order: np.ndarray  # the episode's actions (internal indices); state at t = first t of them in the cover
    t: int
    ret: float  # n-step return
    boot: int  # bootstrap state index into order, -1 if the n-step window reaches the end of the episode


def _mask(inst: GraphInstance, order: np.ndarray, t: int) -> np.ndarray:
    m = np.zeros(inst.n, dtype=bool)
    m[order[:t]] = True
    return m


class S2VLearner:
    """S2V-DQN with DQfD demonstrations.  Deterministic given ``config.seed`` (CPU).

    add_demonstrations(graph, cover) -> order;  pretrain(steps) -> losses;  train(graphs, steps, k) -> stats;
    greedy_cover(graph) -> order;  save(path) / S2VLearner.load(path).
    """

    def __init__(self, config: S2VConfig | None = None):
        self.config = cfg = config or S2VConfig()
        torch.manual_seed(cfg.seed)
        self.net = S2VNet(cfg.embed_dim, cfg.rounds)
        self.target = copy.deepcopy(self.net)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr)
        self.bc_opt = torch.optim.Adam(self.net.parameters(), lr=cfg.bc_lr)
        self.rng = np.random.default_rng(cfg.seed)
        self.replay: deque[_Transition] = deque(maxlen=cfg.buffer_size)
        self.demos: list[_Transition] = []
        self.env_steps = 0  # drives epsilon
        self.updates = 0  # drives target refreshes

    # -- demonstrations
    def add_demonstrations(self, graph: nx.Graph, cover: Iterable[int]) -> list[int]:
        """Store the demonstration transitions of ``cover`` (ordered by :func:`demonstration_order`); returns the order."""
        order = demonstration_order(graph, cover)
        inst = prepare(graph, self.config.msg_scale)
        index = {int(v): i for i, v in enumerate(inst.nodes)}
        self._store(self.demos, inst, np.array([index[v] for v in order], dtype=np.int64), terminal=True)
        return order

    def clear_demonstrations(self) -> None:
        self.demos.clear()

    def lambda_demo(self, k: float) -> float:
        """Weight of the large-margin loss in co-training round (or update index) k: c / (1 + k * decay)."""
        return self.config.demo_c / (1.0 + k * self.config.demo_decay)

    def epsilon(self) -> float:
        c = self.config
        frac = min(1.0, self.env_steps / max(1, c.eps_steps))
        return c.eps_start + (c.eps_end - c.eps_start) * frac

    def _store(self, buf, inst: GraphInstance, order: np.ndarray, terminal: bool) -> None:
        rewards = [-self.config.reward_scale] * len(order)
        for t, (ret, boot) in enumerate(n_step_returns(rewards, self.config.n_step, self.config.gamma, terminal)):
            buf.append(_Transition(inst, order, t, ret, -1 if boot is None else boot))

    # -- losses
    def _q_batch(self, trans: list[_Transition]):
        b = make_batch([(tr.inst, _mask(tr.inst, tr.order, tr.t)) for tr in trans])
        qpad = padded(self.net(b), b)
        actions = torch.tensor([int(tr.order[tr.t]) for tr in trans])
        return qpad, actions

    def _td_targets(self, trans: list[_Transition]) -> torch.Tensor:
        c = self.config
        y = torch.tensor([tr.ret for tr in trans], dtype=torch.float32)
        boot = [i for i, tr in enumerate(trans) if tr.boot >= 0]
        if boot:
            nb = make_batch([(trans[i].inst, _mask(trans[i].inst, trans[i].order, trans[i].boot)) for i in boot])
            with torch.no_grad():
                nxt = padded(self.target(nb), nb).max(dim=1).values
            y[boot] += c.gamma**c.n_step * nxt
        return y

    def _sample(self, buf, size: int) -> list[_Transition]:
        idx = self.rng.choice(len(buf), size=min(size, len(buf)), replace=False)
        return [buf[int(i)] for i in idx]

    def _update(self, k: float) -> float | None:
        c = self.config
        agent = self._sample(self.replay, c.batch_size) if len(self.replay) >= c.learn_start else []
        demo = self._sample(self.demos, c.demo_batch_size) if self.demos else []
        trans = agent + demo
        if not trans:
            return None
        qpad, actions = self._q_batch(trans)
        rows = torch.arange(len(trans))
        q_sa = qpad[rows, actions]
        loss = F.smooth_l1_loss(q_sa, self._td_targets(trans))
        if demo:
            d = slice(len(agent), len(trans))
            je = large_margin_loss(qpad[d], torch.isfinite(qpad[d]), actions[d], c.margin)
            loss = loss + self.lambda_demo(k) * je.mean()
        self.opt.zero_grad()
        loss.backward()
        if c.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.net.parameters(), c.grad_clip)
        self.opt.step()
        self.updates += 1
        if self.updates % c.target_every == 0:
            self.target.load_state_dict(self.net.state_dict())
        return loss.item()

    # -- training
    def pretrain(self, steps: int, batch_size: int | None = None) -> list[float]:
        """Behaviour cloning on the demonstrations: cross-entropy of softmax_{candidates} Q(s, .) against a_E.

        ``steps`` gradient steps of ``batch_size`` (default config.batch_size) demonstration states each, with Adam at
        config.bc_lr.  The target network is refreshed afterwards.  Returns the per-step losses.
        """
        if not self.demos:
            raise ValueError("pretrain needs demonstrations (add_demonstrations)")
        losses = []
        for _ in range(steps):
            qpad, actions = self._q_batch(self._sample(self.demos, batch_size or self.config.batch_size))
            loss = F.cross_entropy(qpad, actions)  # -inf at non-candidates: softmax over candidates only
            self.bc_opt.zero_grad()
            loss.backward()
            self.bc_opt.step()
            losses.append(loss.item())
        self.target.load_state_dict(self.net.state_dict())
        return losses

    def train(self, graphs: list[nx.Graph], steps: int, k: float = 0) -> dict:
        """Run ``steps`` epsilon-greedy environment steps on episodes over ``graphs`` (one drawn uniformly per episode),
        with one gradient update per step (n-step TD on agent and demonstration transitions + lambda_demo(k) J_E).

        An episode still running after the last step is cut: its transitions whose n-step window fits are kept.
        Returns {"episodes", "mean_cover" (of finished episodes, nan if none), "mean_loss" (nan if no update),
        "lambda_demo", "epsilon"}.
        """
        c = self.config
        insts = [prepare(G, c.msg_scale) for G in graphs]
        insts = [inst for inst in insts if len(inst.src)]
        if not insts:
            raise ValueError("train needs at least one graph with an edge")
        inst, mask, order = None, None, []
        covers, losses = [], []
        for _ in range(steps):
            if inst is None:
                inst = insts[int(self.rng.integers(len(insts)))]
                mask, order = np.zeros(inst.n, dtype=bool), []
            cand = np.flatnonzero(residual_degree(inst, mask) > 0)
            if self.rng.random() < self.epsilon():
                a = int(cand[self.rng.integers(len(cand))])
            else:
                with torch.no_grad():
                    b = make_batch([(inst, mask)])
                    a = int(torch.argmax(self.net(b).masked_fill(~b.candidate, float("-inf"))))
            order.append(a)
            mask[a] = True
            self.env_steps += 1
            if not (residual_degree(inst, mask) > 0).any():
                self._store(self.replay, inst, np.array(order, dtype=np.int64), terminal=True)
                covers.append(len(order))
                inst = None
            loss = self._update(k)
            if loss is not None:
                losses.append(loss)
        if inst is not None:
            self._store(self.replay, inst, np.array(order, dtype=np.int64), terminal=False)
        return {
            "episodes": len(covers),
            "mean_cover": float(np.mean(covers)) if covers else float("nan"),
            "mean_loss": float(np.mean(losses)) if losses else float("nan"),
            "lambda_demo": self.lambda_demo(k),
            "epsilon": self.epsilon(),
        }

    def greedy_cover(self, graph: nx.Graph) -> list[int]:
        """The learned greedy policy's vertex order on ``graph`` (see :func:`greedy_cover`)."""
        return greedy_cover(self.net, graph, self.config.msg_scale)

    # -- persistence
    def save(self, path) -> None:
        """Save config, networks, optimisers, counters and RNG state (not the replay or demonstration buffers)."""
        torch.save(
            {
                "config": asdict(self.config),
                "net": self.net.state_dict(),
                "target": self.target.state_dict(),
                "opt": self.opt.state_dict(),
                "bc_opt": self.bc_opt.state_dict(),
                "env_steps": self.env_steps,
                "updates": self.updates,
                "rng": self.rng.bit_generator.state,
            },
            path,
        )

    @classmethod
    def load(cls, path) -> "S2VLearner":
        state = torch.load(path, weights_only=False)
        learner = cls(S2VConfig(**state["config"]))
        learner.net.load_state_dict(state["net"])
        learner.target.load_state_dict(state["target"])
        learner.opt.load_state_dict(state["opt"])
        learner.bc_opt.load_state_dict(state["bc_opt"])
        learner.env_steps, learner.updates = state["env_steps"], state["updates"]
        learner.rng.bit_generator.state = state["rng"]
        return learner
