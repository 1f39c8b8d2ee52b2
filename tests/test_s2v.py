"""Tests of the graph view's S2V-DQN learner (copier_run/combinatorial/s2v.py)."""

import itertools

import networkx as nx
import numpy as np
import pytest
import torch

from copier_run.combinatorial.s2v import (
    S2VConfig,
    S2VLearner,
    S2VNet,
    aggregate,
    demonstration_order,
    greedy_cover,
    large_margin_loss,
    make_batch,
    n_step_returns,
    padded,
    prepare,
    rollout,
)


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """Thread count is the caller's business; here one thread, as two stall badly on the shared 2-core machine."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def covers_every_edge(G, cover):
    for u, v in G.edges():
        if u not in cover and v not in cover:
            return False
    return True


def brute_force_min_cover(G):
    """Smallest cover by enumerating subsets by size (first one in lexicographic order)."""
    V = sorted(G.nodes())
    for k in range(len(V) + 1):
        for S in itertools.combinations(V, k):
            if covers_every_edge(G, set(S)):
                return set(S)


# ------------------------------------------------------------------------------------------------- hand checks


def test_large_margin_loss_by_hand():
    q = torch.tensor(
        [
            [1.0, 2.5, 2.0, 0.5],  # a_E = 2
            [3.0, 2.5, 1.0, 2.9],  # a_E = 0, action 3 invalid
            [0.0, 5.0, 1.0, 1.0],  # a_E = 1
        ]
    )
    valid = torch.tensor([[True] * 4, [True, True, True, False], [True] * 4])
    expert = torch.tensor([2, 0, 1])
    # Row 0: Q + l = [1.8, 3.3, 2.0, 1.3]            -> max 3.3, minus Q(a_E) = 2.0  -> 1.3
    # Row 1: Q + l = [3.0, 3.3, 1.8, (3.7 invalid)]  -> max 3.3, minus 3.0           -> 0.3
    # Row 2: Q + l = [0.8, 5.0, 1.8, 1.8]            -> max 5.0, minus 5.0           -> 0.0
    got = large_margin_loss(q, valid, expert, margin=0.8)
    assert torch.allclose(got, torch.tensor([1.3, 0.3, 0.0]), atol=1e-6)


def test_n_step_returns_by_hand():
    r = [-1.0] * 7
    # gamma = 0.9, n = 5: a full window is -(1 + .9 + .81 + .729 + .6561) = -4.0951
    # t = 0, 1 bootstrap from s_5, s_6; t = 2 ends exactly at the terminal s_7 (no bootstrap);
    # t = 3: -(1 + .9 + .81 + .729) = -3.439, t = 4: -2.71, t = 5: -1.9, t = 6: -1.
    want = [(-4.0951, 5), (-4.0951, 6), (-4.0951, None), (-3.439, None), (-2.71, None), (-1.9, None), (-1.0, None)]
    got = n_step_returns(r, n=5, gamma=0.9, terminal=True)
    assert [b for _, b in got] == [b for _, b in want]
    assert np.allclose([g for g, _ in got], [w for w, _ in want])
    # Cut episode (s_7 not terminal): only the windows that fit, each bootstrapping from s_{t+5}.
    cut = n_step_returns(r, n=5, gamma=0.9, terminal=False)
    assert [b for _, b in cut] == [5, 6, 7]
    assert np.allclose([g for g, _ in cut], [-4.0951] * 3)


def test_demonstration_order_and_stored_returns():
    G = nx.Graph([(0, 1), (0, 2), (0, 3), (3, 4)])
    # residual degrees: 0 has 3, 3 has 2 -> 0 first; then 3 has 1 left (edge 3-4) -> [0, 3]; 4 is redundant.
    assert demonstration_order(G, {0, 3, 4}) == [0, 3]
    # tie (1 and 2 both have 2 uncovered edges on the path 0-1-2-3) goes to the smaller label
    P = nx.path_graph(4)
    assert demonstration_order(P, {1, 2}) == [1, 2]
    with pytest.raises(ValueError):
        demonstration_order(G, {0})  # edge 3-4 uncovered
    with pytest.raises(ValueError):
        demonstration_order(G, {0, 3, 99})
    # stored demonstration transitions on the 4-vertex path: rewards -1/4, n = 2, gamma = 1 -> n-step returns
    # -1/2, -1/4, both ending the episode; Monte-Carlo returns the same here (two steps)
    learner = S2VLearner(S2VConfig(seed=0))
    learner.add_demonstrations(P, {1, 2})
    assert [(tr.t, tr.ret, tr.boot, tr.mc) for tr in learner.demos] == [(0, -0.5, -1, -0.5), (1, -0.25, -1, -0.25)]
    # a longer demonstration: the star 0-{1..5} plus the path 6-7-8-9-10 (11 vertices), cover {0, 7, 9}
    H = nx.Graph([(0, i) for i in range(1, 6)] + [(6, 7), (7, 8), (8, 9), (9, 10)])
    learner.clear_demonstrations()
    assert learner.add_demonstrations(H, {0, 7, 9}) == [0, 7, 9]
    r = 1 / 11
    assert [(tr.t, tr.boot) for tr in learner.demos] == [(0, 2), (1, -1), (2, -1)]
    assert np.allclose([tr.ret for tr in learner.demos], [-2 * r, -2 * r, -r])
    assert np.allclose([tr.mc for tr in learner.demos], [-3 * r, -2 * r, -r])


def test_lambda_demo_and_epsilon_schedules():
    learner = S2VLearner(S2VConfig(eps_steps=1000))
    assert learner.lambda_demo(0) == pytest.approx(0.2)
    assert learner.lambda_demo(10) == pytest.approx(0.2 / 1.5)  # 0.2 / (1 + 10 * 0.05)
    assert learner.epsilon() == pytest.approx(1.0)
    learner.updates = 500
    assert learner.epsilon() == pytest.approx(0.525)  # halfway from 1.0 to 0.05
    learner.updates = 5000
    assert learner.epsilon() == pytest.approx(0.05)


# -------------------------------------------------------------------------------------------- network and acting


@pytest.mark.parametrize("msg_scale", ["mean_degree", "unit"])
def test_sparse_message_passing_equals_dense(msg_scale):
    G = nx.erdos_renyi_graph(9, 0.4, seed=3)
    inst = prepare(G, msg_scale)
    # w = 1 / mean degree = n / (2 |E|), or 1
    assert inst.weight == pytest.approx(9 / (2 * G.number_of_edges()) if msg_scale == "mean_degree" else 1.0)
    cover = np.zeros(9, dtype=bool)
    cover[[2, 5]] = True
    b = make_batch([(inst, cover)])
    # dense residual adjacency, built edge by edge: only edges with neither end in the cover
    A = torch.zeros(9, 9)
    for u, v in G.edges():
        if not cover[u] and not cover[v]:
            A[u, v] = A[v, u] = 1.0
    cand = [v for v in range(9) if A[v].sum() > 0]  # the batch's rows: the residual graph's vertices
    assert b.local.tolist() == cand
    mu = torch.randn(len(cand), 4, generator=torch.Generator().manual_seed(0))
    Ac = A[cand][:, cand]
    assert torch.allclose(aggregate(b, mu), inst.weight * Ac @ mu, atol=1e-6)
    assert torch.equal(b.deg.squeeze(1), Ac.sum(1))
    covered = sum(1 for u, v in G.edges() if cover[u] or cover[v])
    assert torch.allclose(b.aux, torch.tensor([[2 / 9, covered / G.number_of_edges()]]))

    # the whole network against a dense structure2vec over all 9 vertices, written from the paper's formula with
    # x_v = [v in S]: theta1's x-term only reaches vertices in S, whose embeddings no candidate sees, so the
    # reference keeps theta1's bias alone
    torch.manual_seed(1)
    net = S2VNet(embed_dim=8, rounds=3, reg_hidden=5)
    w = inst.weight
    deg = A.sum(1, keepdim=True)
    m = torch.zeros(9, 8)
    with torch.no_grad():
        th4 = torch.relu(net.theta4.weight.T * w)  # (1, p): relu(theta4 w), the same on every edge
        for _ in range(3):
            m = torch.relu(net.theta1 + (w * A @ m) @ net.theta2.weight.T + (deg * th4) @ net.theta3.weight.T)
        pooled = m[cand].sum(0, keepdim=True)  # pooled over the residual graph
        h = torch.relu(net.theta6(torch.cat([pooled.expand(9, -1), m], dim=1)))
        aux = torch.tensor([[2 / 9, covered / G.number_of_edges()]]).expand(9, -1)
        q_dense = net.theta5(torch.cat([h, aux], dim=1)).squeeze(1)
        assert torch.allclose(net(b), q_dense[cand], atol=1e-5)


def test_block_diagonal_batch_equals_separate_forwards():
    torch.manual_seed(0)
    net = S2VNet()
    g1, g2 = prepare(nx.erdos_renyi_graph(15, 0.3, seed=1)), prepare(nx.erdos_renyi_graph(11, 0.3, seed=2))
    m1, m2 = np.zeros(15, dtype=bool), np.zeros(11, dtype=bool)
    m1[[0, 4]] = True
    with torch.no_grad():
        bb = make_batch([(g1, m1), (g2, m2)])
        both = padded(net(bb), bb)
        b1, b2 = make_batch([(g1, m1)]), make_batch([(g2, m2)])
        assert torch.allclose(both[0], padded(net(b1), b1)[0], atol=1e-5)
        assert torch.allclose(both[1, :11], padded(net(b2), b2)[0], atol=1e-5)
        assert torch.isinf(both[1, 11:]).all() and torch.isinf(both[0, [0, 4]]).all()


def test_greedy_cover_is_valid():
    torch.manual_seed(0)
    net = S2VNet()
    rng = np.random.default_rng(0)
    graphs = [nx.erdos_renyi_graph(int(rng.integers(5, 40)), 0.15, seed=i) for i in range(8)]
    # labels that are not 0..n-1, isolated vertices, and a self-loop
    H = nx.relabel_nodes(nx.erdos_renyi_graph(20, 0.2, seed=9), {i: 3 * i + 7 for i in range(20)})
    H.add_nodes_from([1000, 1001, 1002])
    H.add_edge(1002, 1002)
    graphs.append(H)
    for G in graphs:
        order = greedy_cover(net, G)
        assert len(order) == len(set(order))
        assert set(order) <= set(G.nodes())
        assert covers_every_edge(G, set(order))
    assert 1002 in greedy_cover(net, H)  # only it covers its self-loop
    assert greedy_cover(net, nx.empty_graph(6)) == []
    assert greedy_cover(net, nx.Graph()) == []


def test_the_single_graph_greedy_path_takes_the_batched_rollouts_actions():
    """greedy_cover (and model selection's score) build one residual state's batch directly; they must act
    exactly as the general batched rollout of that one state, vertex for vertex, near-ties included."""
    H = nx.relabel_nodes(nx.erdos_renyi_graph(30, 0.2, seed=3), {i: 2 * i + 5 for i in range(30)})
    H.add_nodes_from([500, 501])
    H.add_edge(501, 501)
    H.add_edges_from([(600, 601), (601, 602)])  # a second component
    graphs = [nx.erdos_renyi_graph(n, p, seed=n) for n, p in ((60, 0.15), (150, 0.15), (300, 0.05))] + [H]
    for net_seed, scale in itertools.product((0, 1), ("mean_degree", "unit")):
        torch.manual_seed(net_seed)
        net = S2VNet(embed_dim=16, rounds=3, reg_hidden=8)
        for G in graphs:
            inst = prepare(G, scale)
            expected = [int(inst.nodes[i]) for i in rollout(net, [inst])[0]]
            assert greedy_cover(net, G, scale) == expected


def test_a_lone_states_broadcast_gives_the_same_floats_as_gathering_a_copy_per_row(monkeypatch):
    """A one-state batch (acting: one state per forward) broadcasts its per-state values (s2v.per_row) where the
    general path gathers a copy per row, values[graph_index]; the Q-values must be the same bit for bit, so the
    speed-up changes no action. The gathering reference is put in per_row's place for the second forward."""
    from copier_run.combinatorial import s2v

    torch.manual_seed(0)
    net = S2VNet(embed_dim=16, rounds=3, reg_hidden=8)
    for n, covered in ((40, []), (90, [0, 3, 7]), (150, [1])):
        inst = prepare(nx.erdos_renyi_graph(n, 0.15, seed=n))
        mask = np.zeros(inst.n, dtype=bool)
        mask[covered] = True
        b = make_batch([(inst, mask)])
        with torch.inference_mode():
            broadcast = net(b)
            with monkeypatch.context() as m:
                m.setattr(s2v, "per_row", lambda values, b: values[b.graph_index])
                gathered = net(b)
        assert torch.equal(broadcast, gathered), n


def test_top_fraction_adds_the_best_candidates_of_each_forward_and_never_a_redundant_one():
    """greedy_cover(top_fraction=f): each forward adds its ceil(f x candidates) best candidates in the order of
    their Q-values, skipping a vertex whose uncovered edges the earlier ones of that forward cover. Checked here
    by walking each returned order over the graph itself: a valid cover, every vertex covers an edge still
    uncovered when it is added, and fewer forwards than vertices; a fraction below one candidate is the
    one-vertex policy, and one edge with f = 1 is one vertex (its other end is left: nothing left to cover)."""
    torch.manual_seed(0)
    net = S2VNet(embed_dim=16, rounds=3, reg_hidden=8)
    calls = []
    net.register_forward_hook(lambda mod, inp, out: calls.append(out.shape[0]))
    for n, p in ((60, 0.15), (150, 0.1)):
        G = nx.erdos_renyi_graph(n, p, seed=n)
        for f in (0.05, 0.3, 1.0):
            calls.clear()
            order = greedy_cover(net, G, top_fraction=f)
            assert covers_every_edge(G, set(order)) and len(order) == len(set(order))
            added = set()
            for v in order:
                assert any(u not in added for u in G.neighbors(v)), (f, v)  # an edge of v still uncovered
                added.add(v)
            assert len(calls) < len(order)
            first = sum(1 for v in G if G.degree(v) > 0)
            assert len(order) == 0 or calls[0] == first
        assert greedy_cover(net, G, top_fraction=0.5 / n) == greedy_cover(net, G)
    assert len(greedy_cover(net, nx.Graph([(3, 4)]), top_fraction=1.0)) == 1


def test_one_forward_per_added_vertex():
    torch.manual_seed(0)
    net = S2VNet()
    calls = []
    net.register_forward_hook(lambda mod, inp, out: calls.append(out.shape[0]))
    G = nx.erdos_renyi_graph(80, 0.15, seed=4)
    order = greedy_cover(net, G)
    assert len(calls) == len(order) > 0
    # each forward scores the candidates: at first every vertex with an edge, then fewer as edges get covered
    assert calls[0] == sum(1 for v in G if G.degree(v) > 0)
    assert all(a >= b for a, b in zip(calls, calls[1:])) and calls[-1] >= 2
    calls.clear()
    greedy_cover(net, nx.empty_graph(10))
    assert calls == []


# --------------------------------------------------------------------------------------------------- learning


# (that training beats greedy max-degree against SCIP's optimum: tests/test_s2v_learning.py)


def test_behaviour_cloning_reproduces_optimal_demonstrations():
    graphs = [nx.erdos_renyi_graph(12, 0.3, seed=i) for i in range(20)]
    optimal = [brute_force_min_cover(G) for G in graphs]
    learner = S2VLearner(S2VConfig(seed=0))
    orders = [learner.add_demonstrations(G, S) for G, S in zip(graphs, optimal)]

    def step_accuracy():
        hit = total = 0
        for G, order in zip(graphs, orders):
            inst = prepare(G)
            mask = np.zeros(inst.n, dtype=bool)
            for v in order:  # vertex v has index v: the graphs are labelled 0..11
                with torch.no_grad():
                    b = make_batch([(inst, mask)])
                    q = padded(learner.net(b), b)
                hit += int(torch.argmax(q)) == v
                total += 1
                mask[v] = True
        return hit / total

    before = step_accuracy()
    learner.pretrain(400)
    after = step_accuracy()
    # measured: 0.14 before, 0.85-0.91 after 100-600 steps
    assert before < 0.4 and after >= 0.75, (before, after)
    # the cloned greedy policy finds covers of (near) optimal size
    sizes = [len(learner.greedy_cover(G)) for G in graphs]
    assert np.mean(sizes) <= np.mean([len(S) for S in optimal]) + 0.3


def test_demonstrations_enter_dqn_training():
    """The update adds lambda_demo(k) * J_E on demonstrations: with a large weight (k = 0) it drives the mean J_E
    down and a_E to the argmax; with k = 1e6 (lambda about 4e-4) only the TD loss on demonstrations is left."""
    graphs = [nx.erdos_renyi_graph(12, 0.3, seed=i) for i in range(6)]
    covers = [brute_force_min_cover(G) for G in graphs]

    def run(k):
        # demonstrations only: no warm-up, no play
        learner = S2VLearner(S2VConfig(seed=0, lr=1e-3, demo_c=20.0, warmup_episodes=0, play_episodes=0))
        for G, S in zip(graphs, covers):
            learner.add_demonstrations(G, S)
        learner.train(graphs, 300, k=k)
        trs = learner.demos
        b = make_batch([(tr.inst, np.isin(np.arange(tr.inst.n), tr.order[: tr.t])) for tr in trs])
        with torch.no_grad():
            qpad = padded(learner.net(b), b)  # every graph has 12 vertices: row g = state g
        expert = torch.tensor([int(tr.order[tr.t]) for tr in trs])
        # in vertices: Q is in units of 1/n (reward -1/12 per vertex), so J_E * 12
        je = 12 * large_margin_loss(qpad, torch.isfinite(qpad), expert, 0.8 / 12).mean().item()
        accuracy = (qpad.argmax(dim=1) == expert).float().mean().item()
        return je, accuracy

    je_on, acc_on = run(k=0)
    je_off, acc_off = run(k=1e6)
    # measured: J_E 0.34 and accuracy 0.94 with lambda = 20; J_E 0.73 and accuracy 0.80 with lambda ~ 0
    assert je_on < 0.6 * je_off, (je_on, je_off)
    assert acc_on >= 0.85, acc_on


# ------------------------------------------------------------------------------------------- persistence, seeds


def _small_run(seed):
    graphs = [nx.erdos_renyi_graph(15, 0.2, seed=i) for i in range(5)]
    learner = S2VLearner(S2VConfig(seed=seed, batch_size=16, demo_batch_size=8, warmup_episodes=5, play_episodes=1,
                                   target_every=20, select_every=40))
    learner.add_demonstrations(graphs[0], brute_force_min_cover(graphs[0]))
    learner.set_validation(graphs[3:], [len(brute_force_min_cover(G)) for G in graphs[3:]])
    stats = learner.train(graphs, 120, k=1)
    return learner, stats


def test_save_load_round_trip(tmp_path):
    learner, _ = _small_run(0)
    learner.save(tmp_path / "s2v.pt")
    loaded = S2VLearner.load(tmp_path / "s2v.pt")
    assert loaded.config == learner.config
    G = nx.erdos_renyi_graph(30, 0.15, seed=77)
    b = make_batch([(prepare(G), np.zeros(30, dtype=bool))])
    with torch.no_grad():
        assert torch.equal(learner.net(b), loaded.net(b))
        assert torch.equal(learner.target(b), loaded.target(b))
    assert loaded.updates == learner.updates == 120
    assert loaded.greedy_cover(G) == learner.greedy_cover(G)


def test_same_seed_same_training():
    a, sa = _small_run(3)
    b, sb = _small_run(3)
    c, _ = _small_run(4)
    assert sa == sb
    for (name, pa), pb in zip(a.net.state_dict().items(), b.net.state_dict().values()):
        assert torch.equal(pa, pb), name
    assert any(not torch.equal(pa, pc) for pa, pc in zip(a.net.state_dict().values(), c.net.state_dict().values()))
