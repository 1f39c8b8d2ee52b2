"""Graph view of minimum vertex cover: S2V-DQN (Dai, Khalil et al. 2017) trained with demonstrations as in DQfD
(Hester et al. 2018).

MDP (CoPiEr, Section 3; S2V-DQN's MVC environment).  State: the graph with a partial cover S, represented as the
residual graph (only the edges not yet covered take part in message passing) plus a per-vertex "in S" flag.
Action: a *candidate*, i.e. a vertex not in S with at least one uncovered edge.  Reward: -1/n per added vertex
(n = the graph's vertex count, as S2V-DQN scales it), gamma = 1, so Q(s, a) lies in [-1, 0] and is minus the
fraction of the graph the rest of the cover takes.  The episode ends when every edge is covered.

Q-network (structure2vec, T rounds, embedding dim p; plain torch; messages by a CSR sparse product with the
residual graph's adjacency; several states batch as one block-diagonal matrix of their candidates only, see
:class:`Batch`)::

    mu_v^{t+1} = relu(theta1 x_v + theta2 sum_{u in N(v)} w mu_u^t + theta3 sum_{u in N(v)} relu(theta4 w))
    h(s, v)    = relu(theta6 [sum_{u in R(s)} mu_u, mu_v])            (reg_hidden units)
    Q(s, v)    = theta5 [h(s, v), |S| / n, covered edges / |E|]

x_v = [v in S], which is 0 on every vertex that takes part, so theta1 is a bias; R(s) is the residual part (the
candidates),
as the original pools; the two state features are the original's auxiliary features.  The hidden layer over the
*concatenation* lets the ranking of vertices depend on the state (a sum of a state term and a vertex term cannot).
The edge weight w is 1 in the paper; the default ``msg_scale="mean_degree"`` uses w = 1 / (mean degree of the input
graph), because with w = 1 the T = 5 rounds of sums grow like deg^5 on dense graphs; ``"unit"`` gives w = 1.

Training (the original's loop, ``train``): random-play warm-up episodes fill the replay before the first update;
then every ``play_every`` updates ``play_episodes`` epsilon-greedy episodes are played (in parallel, one batched
forward per step) and each update draws ``batch_size`` agent and ``demo_batch_size`` demonstration transitions and
minimises the squared n-step TD error (n = 2) on both, plus ``lambda_demo(k) * J_E`` on the demonstrations (DQfD's
large-margin loss J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E), l = margin / n off a_E: the margin is in
vertices), lambda_demo(k) = demo_c / (1 + k * demo_decay).  The target network is refreshed every
``target_every`` updates.

Departures, each measured on the committed 100-200 validation graphs (mean cover / label) or for the budget:
the margin weight demo_c = 1 (DQfD's lambda_2; 0.2 left the cloned policy at 1.030, 1 at 1.013); epsilon 0.1 -> 0.01
(DQfD's; training starts from the cloned policy, not from scratch); 2 episodes per 10 updates and 100 warm-up
episodes (the original: 10 and 1000; the budget); 48 agent + 16 demonstration transitions per update (the
original's 64).

Behaviour cloning (``pretrain``, round 0): DQfD's pretraining on the demonstrations only, with the squared error
against each demonstration's Monte-Carlo return (so Q starts at the demonstrated policy's value, not at an
arbitrary level) plus lambda_demo(0) * J_E.  A cover becomes a vertex order by residual degree
(:func:`demonstration_order`).

Model selection (the original keeps the best of its periodic validation scores): with validation graphs set
(``set_validation``), ``pretrain`` and ``train`` score the greedy policy (mean cover size / label) every
``select_every`` updates, at the start and at the end, and keep the best network; the one they started from is a
candidate, so a call never leaves the policy worse on validation.
"""

from __future__ import annotations

import copy
import math
import warnings
from collections import deque
from dataclasses import asdict, dataclass, replace
from typing import Iterable

import networkx as nx
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


@dataclass
class S2VConfig:
    """Hyperparameters (the original S2V-DQN code's values unless a comment says otherwise)."""

    embed_dim: int = 64
    rounds: int = 5  # T, structure2vec message-passing rounds
    reg_hidden: int = 32  # the Q-head's hidden ReLU layer over [pooled, vertex] embeddings
    msg_scale: str = "mean_degree"  # edge weight w: "mean_degree" (1 / mean degree) or "unit" (w = 1)
    lr: float = 1e-4
    batch_size: int = 64  # agent transitions per update
    demo_batch_size: int = 32  # demonstration transitions per update (DQfD; ours)
    n_step: int = 2
    gamma: float = 1.0
    target_every: int = 1000  # gradient updates between target-network refreshes
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_steps: int = 10000  # gradient updates over which epsilon decays linearly (the original: 10000 iterations)
    buffer_size: int = 50000  # agent replay capacity (transitions); demonstrations are kept apart, unbounded
    warmup_episodes: int = 1000  # random-play episodes before the first update (the original: 10 x 100)
    play_every: int = 10  # updates between bouts of play
    play_episodes: int = 10  # epsilon-greedy episodes per bout
    select_every: int = 300  # updates between validation scores (model selection; 0 = off)
    margin: float = 0.8  # DQfD large-margin l(a_E, a) for a != a_E, in vertices (scaled by 1/n like the reward)
    demo_c: float = 0.2  # lambda_demo(k) = demo_c / (1 + k * demo_decay)
    demo_decay: float = 0.05
    bc_lr: float = 1e-3  # learning rate of behaviour-cloning pretraining (its own Adam)
    grad_clip: float = 10.0  # max gradient norm per update (0 = off; ours, not from the papers)
    seed: int = 0

    def __post_init__(self):
        if self.msg_scale not in ("mean_degree", "unit"):
            raise ValueError(f"msg_scale must be 'mean_degree' or 'unit', not {self.msg_scale!r}")


# ------------------------------------------------------------------------------------------- graphs and states


@dataclass(frozen=True)
class GraphInstance:
    """A graph prepared for the network: vertices relabelled 0..n-1 in sorted label order.

    ``src``/``dst`` hold every edge in both directions (a self-loop once), sorted by (dst, src) so that a batch's
    sparse adjacency is coalesced by construction; ``weight`` is the message weight w; ``edges`` = |E|.
    """

    nodes: np.ndarray
    src: np.ndarray
    dst: np.ndarray
    weight: float
    edges: int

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
    src, dst = src[by_row].astype(np.int32), dst[by_row].astype(np.int32)  # int32: half the memory traffic
    if msg_scale == "unit":
        weight = 1.0
    elif msg_scale == "mean_degree":
        weight = 1.0 / max(1.0, len(src) / max(1, len(nodes)))
    else:
        raise ValueError(f"msg_scale must be 'mean_degree' or 'unit', not {msg_scale!r}")
    return GraphInstance(nodes, src, dst, weight, len(edges))


def residual_degree(inst: GraphInstance, in_cover: np.ndarray) -> np.ndarray:
    """Number of uncovered edges at each vertex (0 for vertices in the cover)."""
    unc = ~(in_cover[inst.src] | in_cover[inst.dst])
    return np.bincount(inst.src[unc], minlength=inst.n)


@dataclass
class Batch:
    """Several states as one block-diagonal graph of their residual parts.

    Only the candidates (vertices with an uncovered edge) take part: a vertex in S or with no uncovered edge has
    no message to send or receive, is not pooled and is not an action, so leaving it out changes no Q-value of a
    candidate and saves most of the work late in an episode.  Row r is vertex ``local[r]`` of state
    ``graph_index[r]``.
    """

    adj: torch.Tensor  # (N, N) sparse CSR, symmetric: adj[v, u] = w for each uncovered edge u - v (block diagonal)
    deg: torch.Tensor  # (N, 1) residual degree (number of uncovered edges)
    w: torch.Tensor  # (num_graphs, 1) message weight w of each state's graph
    aux: torch.Tensor  # (num_graphs, 2) state features: |S| / n, covered edges / |E|
    graph_index: torch.Tensor  # (N,) state of each row
    local: torch.Tensor  # (N,) the row's vertex index in its graph
    widths: np.ndarray  # (num_graphs,) vertex count n of each state's graph

    @property
    def num_graphs(self) -> int:
        return len(self.widths)


def make_batch(states: list[tuple[GraphInstance, np.ndarray]]) -> Batch:
    """Batch states given as (instance, boolean in-cover mask over its vertices); one numpy pass over all of them."""
    widths = np.array([inst.n for inst, _ in states], dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(widths)[:-1]])  # offsets in the space of all vertices of all states
    lens = np.array([len(inst.src) for inst, _ in states], dtype=np.int64)
    src = np.concatenate([inst.src + o for (inst, _), o in zip(states, start)])
    dst = np.concatenate([inst.dst + o for (inst, _), o in zip(states, start)])
    mask = np.concatenate([m for _, m in states])
    unc = ~(mask[src] | mask[dst])
    s, d = src[unc], dst[unc]
    deg = np.bincount(s, minlength=int(widths.sum()))
    cand = np.flatnonzero(deg)
    relabel = np.empty(len(deg), dtype=np.int64)
    relabel[cand] = np.arange(len(cand))
    # each state's entries are sorted by (dst, src) and the states follow each other, and cand is sorted: the
    # relabelled rows come out sorted, as CSR needs
    row, col = relabel[d], relabel[s]
    edge_graph = np.repeat(np.arange(len(states)), lens)
    wts = np.array([inst.weight for inst, _ in states], dtype=np.float32)
    # uncovered edges per state: a non-loop edge appears twice in src/dst, a self-loop once
    half = np.where(src == dst, 1.0, 0.5)[unc]
    uncovered = np.bincount(edge_graph[unc], weights=half, minlength=len(states))
    in_s = np.bincount(np.repeat(np.arange(len(states)), widths), weights=mask, minlength=len(states))
    edges = np.array([max(1, inst.edges) for inst, _ in states])
    aux = np.stack([in_s / np.maximum(1, widths), 1.0 - uncovered / edges], axis=1)
    gidx = np.repeat(np.arange(len(states)), widths)[cand]
    crow = np.concatenate([[0], np.cumsum(np.bincount(row, minlength=len(cand)))])
    with warnings.catch_warnings():  # torch's "CSR support is in beta" notice, once per process, on the user's stderr
        warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta", category=UserWarning)
        # the indices are built sorted and in range above: torch's invariant check would only cost time
        adj = torch.sparse_csr_tensor(torch.from_numpy(crow), torch.from_numpy(col),
                                      torch.from_numpy(wts[edge_graph[unc]]), (len(cand), len(cand)),
                                      check_invariants=False)
    return Batch(
        adj=adj,
        deg=torch.from_numpy(deg[cand].astype(np.float32)).unsqueeze(1),
        w=torch.from_numpy(wts).unsqueeze(1),
        aux=torch.from_numpy(aux.astype(np.float32)),
        graph_index=torch.from_numpy(gidx),
        local=torch.from_numpy(cand - start[gidx]),
        widths=widths,
    )


class _SymmetricSpMM(torch.autograd.Function):
    """A @ x for a constant symmetric sparse A; the gradient A^T g is A @ g (CSR has no autograd of its own)."""

    @staticmethod
    def forward(ctx, adj, x):
        ctx.adj = adj
        return adj @ x

    @staticmethod
    def backward(ctx, grad):
        return None, ctx.adj @ grad


def aggregate(b: Batch, mu: torch.Tensor) -> torch.Tensor:
    """Sparse message passing: out[v] = sum over uncovered edges (u - v) of w mu[u], i.e. w A @ mu, A sparse.

    (A CSR product was 4x faster than torch.sparse.mm on COO, which was 4x faster than gather + index_add_.)
    """
    if not torch.is_grad_enabled():  # acting (inference mode): no backward to define, and a Function call costs
        return b.adj @ mu  # more than the product itself on a small residual graph; the same product, the same floats
    return _SymmetricSpMM.apply(b.adj, mu)


# ---------------------------------------------------------------------------------------------------- network


def per_row(values: torch.Tensor, b: Batch) -> torch.Tensor:
    """(num_graphs, k) per-state values repeated for each row of the batch: ``values[b.graph_index]``.

    A lone state (acting: greedy_order, one per forward) gets a broadcast view instead of the copy, the same
    floats in every sum it enters; at 1000 vertices the gathers were about a sixth of a forward.
    """
    if b.num_graphs == 1:
        return values.expand(len(b.graph_index), -1)
    return values[b.graph_index]


class S2VNet(nn.Module):
    """structure2vec Q-network; ``forward(batch)`` returns Q(s, v) for every row (candidate) of the batch."""

    def __init__(self, embed_dim: int = 64, rounds: int = 5, reg_hidden: int = 32):
        super().__init__()
        p = embed_dim
        self.rounds = rounds
        # theta1 x_v + bias with x_v = [v in S] = 0 for every candidate: only the bias is left
        self.theta1 = nn.Parameter(torch.empty(p).uniform_(-1.0, 1.0))
        self.theta2 = nn.Linear(p, p, bias=False)  # neighbours' embeddings
        self.theta3 = nn.Linear(p, p, bias=False)  # edge-weight term
        self.theta4 = nn.Linear(1, p, bias=False)
        self.theta6 = nn.Linear(2 * p, reg_hidden)  # hidden layer over [pooled, vertex]
        self.theta5 = nn.Linear(reg_hidden + 2, 1)  # output over [hidden, state features]

    def embed(self, b: Batch) -> torch.Tensor:
        # w is the same on every edge of a graph, so sum_{u in N(v)} relu(theta4 w) = deg_v relu(theta4 w); theta3
        # is linear, so its term is deg_v theta3 relu(theta4 w): one vector per graph, fixed over the rounds.
        edge_term = b.deg * per_row(self.theta3(F.relu(self.theta4(b.w))), b)
        base = self.theta1 + edge_term
        mu = F.relu(base)  # the first round: mu^0 = 0 sends no message
        w2 = self.theta2.weight  # F.linear, not the module call: the same product, without the hooks' overhead
        for _ in range(self.rounds - 1):
            mu = F.relu(base + F.linear(aggregate(b, mu), w2))
        return mu

    def forward(self, b: Batch) -> torch.Tensor:
        mu = self.embed(b)
        p = mu.shape[1]
        pooled = torch.zeros(b.num_graphs, p).index_add_(0, b.graph_index, mu)  # the residual graph's vertices
        # theta6 [pooled, mu_v] = W_pool pooled + W_vertex mu_v: the pooled half once per state, then broadcast
        w = self.theta6.weight
        state = pooled @ w[:, :p].T + self.theta6.bias
        h = F.relu(per_row(state, b) + mu @ w[:, p:].T)
        return self.theta5(torch.cat([h, per_row(b.aux, b)], dim=1)).squeeze(1)


def padded(values: torch.Tensor, b: Batch, fill: float = float("-inf")) -> torch.Tensor:
    """(num_graphs, max n) table of the rows' values at their vertices, ``fill`` at non-candidates and padding."""
    out = torch.full((b.num_graphs, int(b.widths.max())), fill, dtype=values.dtype)
    return out.index_put((b.graph_index, b.local), values)


# -------------------------------------------------------------------------------------------- the pure pieces


def large_margin_loss(q: torch.Tensor, valid: torch.Tensor, expert: torch.Tensor, margin) -> torch.Tensor:
    """DQfD supervised loss per state: max_{a valid} [Q(s, a) + l(a_E, a)] - Q(s, a_E), l = margin off a_E, 0 on it.

    q: (B, A) Q-values; valid: (B, A) bool; expert: (B,) index of a_E (must be valid); margin: a number or a (B,)
    tensor (one per state).  Returns (B,).
    """
    margin = torch.as_tensor(margin, dtype=q.dtype)
    bonus = margin.reshape(-1, 1).expand_as(q).clone() if margin.dim() else torch.full_like(q, float(margin))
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
def rollout(net: S2VNet, insts: list[GraphInstance], eps: float = 0.0, rng: np.random.Generator | None = None
            ) -> list[np.ndarray]:
    """Play one episode on each instance at once: each step one batched forward over the unfinished episodes.

    With probability ``eps`` (per episode and step, drawn from ``rng``) a uniformly random candidate, else
    argmax_v Q(s, v) over the candidates.  Returns each episode's actions (internal indices) in order.  Each
    episode keeps its own uncovered edges (an instance with only those), so a step costs the residual's size.
    """
    masks = [np.zeros(inst.n, dtype=bool) for inst in insts]
    residual = list(insts)
    orders: list[list[int]] = [[] for _ in insts]
    active = [i for i, inst in enumerate(insts) if len(inst.src)]
    while active:
        explore = {i for i in active if eps > 0 and rng.random() < eps}
        for i in sorted(explore):
            cand = np.unique(residual[i].src)
            orders[i].append(int(cand[rng.integers(len(cand))]))
        greedy = [i for i in active if i not in explore]
        if greedy:
            b = make_batch([(residual[i], masks[i]) for i in greedy])
            best = padded(net(b), b).argmax(dim=1).tolist()
            for i, a in zip(greedy, best):
                orders[i].append(int(a))
        for i in active:
            a, r = orders[i][-1], residual[i]
            masks[i][a] = True
            keep = (r.src != a) & (r.dst != a)
            residual[i] = replace(r, src=r.src[keep], dst=r.dst[keep])
        active = [i for i in active if len(residual[i].src)]
    return [np.array(o, dtype=np.int64) for o in orders]


def _residual_batch(inst: GraphInstance, added: int) -> tuple[Batch, np.ndarray]:
    """:func:`make_batch` of one state whose instance holds only its uncovered edges (``added`` vertices in S);
    also returns the candidates.  The same arrays in the same order as make_batch builds, so the network's
    Q-values are the same floats: it only skips the masks and concatenations that a lone residual state does not need.
    """
    n, src, dst = inst.n, inst.src, inst.dst
    deg = np.bincount(src, minlength=n)
    cand = np.flatnonzero(deg)
    relabel = np.empty(n, dtype=np.int64)
    relabel[cand] = np.arange(len(cand))
    row, col = relabel[dst], relabel[src]
    uncovered = np.where(src == dst, 1.0, 0.5).sum()  # halves and ones: exact in float64, as make_batch's bincount
    aux = np.array([[added / max(1, n), 1.0 - uncovered / max(1, inst.edges)]]).astype(np.float32)
    crow = np.concatenate([[0], np.cumsum(np.bincount(row, minlength=len(cand)))])
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta", category=UserWarning)
        adj = torch.sparse_csr_tensor(torch.from_numpy(crow), torch.from_numpy(col),
                                      torch.full((len(col),), inst.weight, dtype=torch.float32),
                                      (len(cand), len(cand)), check_invariants=False)
    return Batch(
        adj=adj,
        deg=torch.from_numpy(deg[cand].astype(np.float32)).unsqueeze(1),
        w=torch.tensor([[inst.weight]], dtype=torch.float32),
        aux=torch.from_numpy(aux),
        graph_index=torch.zeros(len(cand), dtype=torch.int64),
        local=torch.from_numpy(cand),
        widths=np.array([n], dtype=np.int64),
    ), cand


@torch.inference_mode()
def greedy_order(net: S2VNet, inst: GraphInstance, top_fraction: float = 0.0) -> np.ndarray:
    """The greedy episode on one instance: ``rollout(net, [inst])[0]`` (the same actions; a test checks it), in
    about two thirds of its time, which is what the view's solves and model selection's scores spend.

    ``top_fraction`` > 0 is not the trained policy but a faster one for graphs much larger than the training
    scale (S2V-DQN's embeddings change little when one vertex of a large graph is covered): each forward adds
    its ``ceil(top_fraction x candidates)`` best candidates in the order of their Q-values, skipping one whose
    uncovered edges the vertices added before it in that forward already cover. 0 adds one vertex per forward.
    """
    order: list[int] = []
    while len(inst.src):
        b, cand = _residual_batch(inst, len(order))
        q = net(b)
        k = math.ceil(top_fraction * len(cand)) if top_fraction > 0 else 1
        if k <= 1:
            picks = [int(cand[int(q.argmax())])]  # the first maximum, as padded(...).argmax: cand is ascending
        else:
            picks, taken = [], np.zeros(inst.n, dtype=bool)
            for r in np.argsort(-q.numpy(), kind="stable")[:k]:  # ties: the lower vertex first, as argmax
                v = int(cand[r])
                lo, hi = np.searchsorted(inst.dst, [v, v + 1])  # v's uncovered edges (dst-sorted; symmetric)
                if not taken[inst.src[lo:hi]].all():
                    picks.append(v)
                    taken[v] = True
        order.extend(picks)
        if len(picks) == 1:
            keep = (inst.src != picks[0]) & (inst.dst != picks[0])
        else:
            gone = np.zeros(inst.n, dtype=bool)
            gone[picks] = True
            keep = ~(gone[inst.src] | gone[inst.dst])
        inst = replace(inst, src=inst.src[keep], dst=inst.dst[keep])
    return np.array(order, dtype=np.int64)


def greedy_cover(net: S2VNet, G: nx.Graph, msg_scale: str = "mean_degree", top_fraction: float = 0.0) -> list[int]:
    """Greedy policy: add argmax_v Q(s, v) over the candidates until every edge is covered.

    One forward pass per added vertex over the residual graph's candidates (``top_fraction``: see
    :func:`greedy_order`).  Returns the added vertex labels in order (the cover is their set; empty for a graph
    without edges).  ``msg_scale`` must match the net's training.
    """
    inst = prepare(G, msg_scale)
    return [int(inst.nodes[i]) for i in greedy_order(net, inst, top_fraction)]


# ---------------------------------------------------------------------------------------------------- learner


@dataclass
class _Transition:
    inst: GraphInstance
    order: np.ndarray  # the episode's actions (internal indices); state at t = first t of them in the cover
    t: int
    ret: float  # n-step return
    boot: int  # bootstrap state index into order, -1 if the n-step window reaches the end of the episode
    mc: float  # Monte-Carlo return from t (finished episodes; the behaviour-cloning target)


def _mask(inst: GraphInstance, order: np.ndarray, t: int) -> np.ndarray:
    m = np.zeros(inst.n, dtype=bool)
    m[order[:t]] = True
    return m


class S2VLearner:
    """S2V-DQN with DQfD demonstrations and model selection on validation graphs.  Deterministic given
    ``config.seed`` (CPU).

    add_demonstrations(graph, cover) -> order;  set_validation(graphs, label sizes);  pretrain(steps) -> stats;
    train(graphs, updates, k) -> stats;  greedy_cover(graph) -> order;  save(path) / S2VLearner.load(path).
    """

    def __init__(self, config: S2VConfig | None = None):
        self.config = cfg = config or S2VConfig()
        torch.manual_seed(cfg.seed)
        self.net = S2VNet(cfg.embed_dim, cfg.rounds, cfg.reg_hidden)
        self.target = copy.deepcopy(self.net)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr)
        self.bc_opt = torch.optim.Adam(self.net.parameters(), lr=cfg.bc_lr)
        self.rng = np.random.default_rng(cfg.seed)
        self.replay: deque[_Transition] = deque(maxlen=cfg.buffer_size)
        self.demos: list[_Transition] = []
        self.val: list[tuple[GraphInstance, float]] = []  # validation graphs with their label sizes
        self.updates = 0  # drives epsilon and target refreshes
        self.warmed_up = False

    # -- demonstrations and validation
    def add_demonstrations(self, graph: nx.Graph, cover: Iterable[int]) -> list[int]:
        """Store the demonstration transitions of ``cover`` (ordered by :func:`demonstration_order`); returns the order."""
        order = demonstration_order(graph, cover)
        inst = prepare(graph, self.config.msg_scale)
        index = {int(v): i for i, v in enumerate(inst.nodes)}
        self._store(self.demos, inst, np.array([index[v] for v in order], dtype=np.int64), terminal=True)
        return order

    def clear_demonstrations(self) -> None:
        self.demos.clear()

    def set_validation(self, graphs: list[nx.Graph], label_sizes: list[float]) -> None:
        """Graphs (with edges) and their reference cover sizes on which model selection scores the policy."""
        self.val = [(prepare(G, self.config.msg_scale), float(s)) for G, s in zip(graphs, label_sizes)
                    if G.number_of_edges() and s > 0]

    def validation_ratio(self) -> float:
        """Mean greedy cover size / label over the validation graphs (nan without them).

        One graph at a time, as the view solves a graph (``greedy_cover``): a batched rollout sums the
        messages in another order, and its float differences flip near-ties of argmax Q (measured on the 30
        100-200 validation graphs: other covers on 8 with an earlier round-0 network, a cover of another size
        on 1 with the committed one), so it would select by another policy's score.
        """
        if not self.val:
            return float("nan")
        return float(np.mean([len(greedy_order(self.net, inst)) / s for inst, s in self.val]))

    def lambda_demo(self, k: float) -> float:
        """Weight of the large-margin loss in co-training round (or update index) k: c / (1 + k * decay)."""
        return self.config.demo_c / (1.0 + k * self.config.demo_decay)

    def epsilon(self) -> float:
        c = self.config
        frac = min(1.0, self.updates / max(1, c.eps_steps))
        return c.eps_start + (c.eps_end - c.eps_start) * frac

    def _store(self, buf, inst: GraphInstance, order: np.ndarray, terminal: bool) -> None:
        c = self.config
        rewards = [-1.0 / inst.n] * len(order)
        for t, (ret, boot) in enumerate(n_step_returns(rewards, c.n_step, c.gamma, terminal)):
            mc = sum(c.gamma**i * r for i, r in enumerate(rewards[t:]))
            buf.append(_Transition(inst, order, t, ret, -1 if boot is None else boot, mc))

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

    def _margin_loss(self, qpad, actions, trans) -> torch.Tensor:
        margins = torch.tensor([self.config.margin / tr.inst.n for tr in trans], dtype=torch.float32)
        return large_margin_loss(qpad, torch.isfinite(qpad), actions, margins).mean()

    def _sample(self, buf, size: int) -> list[_Transition]:
        idx = self.rng.choice(len(buf), size=min(size, len(buf)), replace=False)
        return [buf[int(i)] for i in idx]

    def _step(self, opt, loss) -> None:
        opt.zero_grad()
        loss.backward()
        if self.config.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.net.parameters(), self.config.grad_clip)
        opt.step()

    def _update(self, k: float) -> float | None:
        c = self.config
        agent = self._sample(self.replay, c.batch_size) if self.replay else []
        demo = self._sample(self.demos, c.demo_batch_size) if self.demos and c.demo_batch_size else []
        trans = agent + demo
        if not trans:
            return None
        qpad, actions = self._q_batch(trans)
        q_sa = qpad[torch.arange(len(trans)), actions]
        loss = F.mse_loss(q_sa, self._td_targets(trans))
        if demo:
            d = slice(len(agent), len(trans))
            loss = loss + self.lambda_demo(k) * self._margin_loss(qpad[d], actions[d], demo)
        self._step(self.opt, loss)
        self.updates += 1
        if self.updates % c.target_every == 0:
            self.target.load_state_dict(self.net.state_dict())
        return loss.item()

    # -- model selection
    def _selector(self):
        """(consider, finish): ``consider()`` scores the current network and remembers it if strictly best so far
        (the starting network is scored first); ``finish()`` puts the best back and returns its score."""
        if not self.val:
            return (lambda: None), (lambda: float("nan"))
        best = {"score": self.validation_ratio(), "state": copy.deepcopy(self.net.state_dict()), "scores": []}
        best["scores"].append(best["score"])

        def consider():
            s = self.validation_ratio()
            best["scores"].append(s)
            if s < best["score"] - 1e-12:
                best["score"], best["state"] = s, copy.deepcopy(self.net.state_dict())

        def finish():
            consider()
            self.net.load_state_dict(best["state"])
            self.target.load_state_dict(best["state"])
            self.last_scores = best["scores"]
            return best["score"]

        return consider, finish

    # -- training
    def pretrain(self, steps: int, batch_size: int | None = None) -> dict:
        """Behaviour cloning (DQfD's pretraining) on the demonstrations: squared error of Q(s, a_E) against the
        demonstration's Monte-Carlo return plus lambda_demo(0) * J_E, ``steps`` Adam steps at config.bc_lr of
        ``batch_size`` (default config.batch_size) states; the best network on validation is kept (the untrained
        one included).  The target network is refreshed afterwards.  Returns {"losses", "validation"}.
        """
        if not self.demos:
            raise ValueError("pretrain needs demonstrations (add_demonstrations)")
        c = self.config
        consider, finish = self._selector()
        losses = []
        for i in range(1, steps + 1):
            trans = self._sample(self.demos, batch_size or c.batch_size)
            qpad, actions = self._q_batch(trans)
            q_sa = qpad[torch.arange(len(trans)), actions]
            mc = torch.tensor([tr.mc for tr in trans], dtype=torch.float32)
            loss = F.mse_loss(q_sa, mc) + self.lambda_demo(0) * self._margin_loss(qpad, actions, trans)
            self._step(self.bc_opt, loss)
            losses.append(loss.item())
            if c.select_every and i % c.select_every == 0 and i < steps:
                consider()
        score = finish()
        self.target.load_state_dict(self.net.state_dict())
        return {"losses": losses, "validation": score}

    def _play(self, insts: list[GraphInstance], episodes: int, eps: float) -> list[int]:
        chosen = [insts[int(i)] for i in self.rng.integers(len(insts), size=episodes)]
        orders = rollout(self.net, chosen, eps, self.rng)
        for inst, order in zip(chosen, orders):
            self._store(self.replay, inst, order, terminal=True)
        return [len(o) for o in orders]

    def train(self, graphs: list[nx.Graph], steps: int, k: float = 0) -> dict:
        """``steps`` gradient updates of DQN on episodes over ``graphs`` (drawn uniformly per episode), with
        ``play_episodes`` epsilon-greedy episodes before every ``play_every`` updates (and ``warmup_episodes``
        random ones before the first update of the learner's life); the best network on validation is kept.

        Returns {"episodes", "mean_cover" (of the played episodes, nan if none), "mean_loss" (nan if no update),
        "lambda_demo", "epsilon", "validation" (the kept network's score, nan without validation graphs)}.
        """
        c = self.config
        insts = [prepare(G, c.msg_scale) for G in graphs]
        insts = [inst for inst in insts if len(inst.src)]
        if not insts:
            raise ValueError("train needs at least one graph with an edge")
        if steps <= 0:
            return {"episodes": 0, "mean_cover": float("nan"), "mean_loss": float("nan"),
                    "lambda_demo": self.lambda_demo(k), "epsilon": self.epsilon(), "validation": float("nan")}
        consider, finish = self._selector()
        covers, losses = [], []
        if not self.warmed_up and c.warmup_episodes:
            for start in range(0, c.warmup_episodes, 100):  # random play needs no forward; chunks bound memory
                self._play(insts, min(100, c.warmup_episodes - start), 1.0)
        self.warmed_up = True
        for i in range(steps):
            if c.play_episodes and i % c.play_every == 0:
                covers += self._play(insts, c.play_episodes, self.epsilon())
            loss = self._update(k)
            if loss is not None:
                losses.append(loss)
            if c.select_every and (i + 1) % c.select_every == 0 and i + 1 < steps:
                consider()
        score = finish()
        return {
            "episodes": len(covers),
            "mean_cover": float(np.mean(covers)) if covers else float("nan"),
            "mean_loss": float(np.mean(losses)) if losses else float("nan"),
            "lambda_demo": self.lambda_demo(k),
            "epsilon": self.epsilon(),
            "validation": score,
        }

    def greedy_cover(self, graph: nx.Graph, top_fraction: float = 0.0) -> list[int]:
        """The learned greedy policy's vertex order on ``graph`` (see :func:`greedy_cover`)."""
        return greedy_cover(self.net, graph, self.config.msg_scale, top_fraction)

    # -- persistence
    def save(self, path) -> None:
        """Save config, networks, optimisers, counters and RNG state (not the replay, demonstration or validation
        sets)."""
        torch.save(
            {
                "config": asdict(self.config),
                "net": self.net.state_dict(),
                "target": self.target.state_dict(),
                "opt": self.opt.state_dict(),
                "bc_opt": self.bc_opt.state_dict(),
                "updates": self.updates,
                "warmed_up": self.warmed_up,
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
        learner.updates, learner.warmed_up = state["updates"], state["warmed_up"]
        learner.rng.bit_generator.state = state["rng"]
        return learner
