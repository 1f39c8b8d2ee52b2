"""Structured configs: the schema that the YAML files under ``configs/`` are checked against.

Hydra merges every YAML file and command-line override into these dataclasses, so a misspelt key
or a value of the wrong type is rejected while composing, before anything runs or is written.
Checks that need more than a type (index ranges, positivity, a registered env id) live in
:func:`copier_run.families.make_plan`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass, make_dataclass
from enum import Enum
from typing import Any, Optional, Union, get_args, get_origin, get_type_hints

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf, open_dict


class Method(str, Enum):
    """What is trained: CoPiEr or one of the paper's baselines."""

    copier = "copier"  # one policy per view, teaching each other
    single = "single"  # one policy per view, each alone on the whole budget: "A (PG)", "B (PG)"
    union = "union"  # one policy on data from every view, missing coordinates zeroed: "A (All)"
    full = "full"  # one policy on the unsplit state: "A + B"
    retrospective = "retrospective"  # combinatorial: each learned view imitating its own best solutions
    scip = "scip"  # combinatorial: SCIP's default node selection at the same node budget (the MILP for paths)
    scip_qcqp = "scip_qcqp"  # env=path_planning: SCIP's default on the QCQP at the QCQP's node budget
    scip_sum = "scip_sum"  # env=path_planning: SCIP's default on the MILP at both views' budgets added
    approx = "approx"  # env=mvc: the 2-approximation (a floor)
    gurobi = "gurobi"  # combinatorial: Gurobi at the same node budget (optional gurobipy, size-limited licence)
    oracle = "oracle"  # env=mvc: SCIP with the oracle node selector (the label its target) at the same node budget
    greedy = "greedy"  # env=mvc: greedy max-degree (the simplest method that does the graph view's job)
    greedy_pruned = "greedy_pruned"  # env=mvc: greedy max-degree, then its redundant vertices removed
    labels = "labels"  # combinatorial: the instance set and every split's labels only (the reusable part)


class ExchangeMode(str, Enum):
    interactive = "interactive"  # Algorithms 4-5: partner's action distribution on my states
    trajectory = "trajectory"  # Algorithm 2: the better view's trajectories are demonstrations
    none = "none"


class AuxLoss(str, Enum):
    kl = "kl"  # KL(partner || self) between output distributions
    bc = "bc"  # negative log-likelihood of the partner's (or demonstrator's) action


class LamSchedule(str, Enum):
    constant = "constant"
    linear = "linear"  # from lam at the first iteration to lam_final at the last


class LoggerKind(str, Enum):
    """What a run records beyond its metadata: the CSV, or the CSV and TensorBoard events."""

    csv = "csv"  # only the CSV
    tensorboard = "tensorboard"  # also <stem>.tb/: SB3's train/* scalars and copier/<column> (tblog.py)


class EvalSplit(str, Enum):
    """The instances a combinatorial run's final models are scored on."""

    test = "test"  # the reported runs
    validation = "validation"  # a settings sweep's runs: the test instances are never labelled or solved


class Family(str, Enum):
    """The experiment family an env group selects; each has its own schema, views and learners."""

    control = "control"  # gymnasium tasks; views are coordinate subsets (Algorithm 1, 3-5)
    mvc = "mvc"  # minimum vertex cover: a graph view and an ILP view (Algorithm 2)
    path_planning = "path_planning"  # risk-aware path planning: a MILP view and a QCQP view (Algorithm 2)


@dataclass
class EnvConfig:
    """A gymnasium environment with a Box observation: the full state that views project."""

    family: Family = Family.control
    id: str = MISSING  # a gymnasium id; required (env=gym env.id=...)
    #: the split used when ``views=default``: first_second, odd_even, full or thirds
    default_views: str = "first_second"
    #: per-env default weight of the auxiliary loss (top-level ``lam`` refers to it)
    lam: float = 0.1
    #: learner settings this env needs, applied over every view's learner config (e.g. Swimmer's
    #: discount): any LearnerConfig key; unset (null) keys leave the learner's own value
    learner: "LearnerOverrides" = field(default_factory=lambda: LearnerOverrides())
    #: keyword arguments for ``gymnasium.make``
    kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass
class MvcSplitSizes:
    """Instances per split (the paper's, per scale): labelled + unlabelled = 75 training graphs."""

    labelled: int = 15
    unlabelled: int = 60
    validation: int = 30
    test: int = 45


class LabelStart(str, Enum):
    """How an MVC label is made (mvc_run.LABEL_RULES): SCIP from nothing; SCIP from the pruned greedy
    cover (its first incumbent); or ``best_of``, SCIP from nothing and then the smaller of its cover and
    the pruned greedy one. The last two never lose to pruned greedy; best_of does not steer SCIP's
    search (at 400-500 vertices and 60 s the start held SCIP at the greedy cover: docs/mvc.md)."""

    none = "none"
    pruned_greedy = "pruned_greedy"
    best_of = "best_of"


@dataclass
class MvcEnvConfig:
    """Minimum vertex cover on Erdos-Renyi graphs (p = 0.15), generated from ``instance_seed``."""

    family: Family = Family.mvc
    scale: str = "100-200"  # vertices per graph: 100-200, 200-300, 300-400 or 400-500
    edge_p: float = 0.15
    node_budget: int = 100  # branch-and-bound nodes per ILP solve; env/mvc.yaml: the scale's MVC_NODE_BUDGETS
    instance_seed: int = 0  # the graphs do not change with the run's seed
    sizes: MvcSplitSizes = field(default_factory=MvcSplitSizes)
    rounds: int = 4  # co-training rounds; round r adds unlabelled batch r
    label_time_limit: float = 60.0  # SCIP seconds per labelled graph (the paper: Gurobi, 1 hour)
    best_time_limit: float = 120.0  # SCIP seconds per test graph for its best-known objective
    label_jobs: int = 2  # labelling processes at once (one single-threaded SCIP each)
    label_start: LabelStart = LabelStart.none  # how a label is made (LabelStart, mvc_run.LABEL_RULES)
    data_dir: str = "data/mvc"  # the graph and label cache (plain files)
    #: the split the final models solve; unset (null) is the test split. Optional so that a record
    #: written before this key existed is the same config as an unset one
    eval_split: Optional[EvalSplit] = None


@dataclass
class PathSplitSizes:
    """Maps per split: 100 training maps (labelled + unlabelled + validation) and 50 test maps."""

    labelled: int = 20
    unlabelled: int = 64
    validation: int = 16
    test: int = 50


@dataclass
class PathEnvConfig:
    """Risk-aware path planning (Ono and Williams 2008) on maps generated from ``instance_seed``."""

    family: Family = Family.path_planning
    maps: str = "code"  # obstacle generator: code (18 squares of 0.075), appendix (10 of 0.01-0.02), smoke
    waypoints: int = 20  # N segments from start to goal
    directions: int = 50  # linearisation of the path length
    sigma2: float = 1e-4  # position covariance grows by sigma2 * I per step
    risk_bound: float = 0.005  # Delta: the whole path's collision risk, split over its constraints (Boole)
    big_m: Optional[float] = None  # the MILP's disjunctions; None: each row's tight M (1e4 lets margins slip 0.01)
    milp_node_budget: int = 500  # branch-and-bound nodes per MILP solve (the code: 500)
    qcqp_node_budget: int = 5000  # spatial branch-and-bound nodes per QCQP solve (the code: 5000)
    instance_seed: int = 0
    sizes: PathSplitSizes = field(default_factory=PathSplitSizes)
    rounds: int = 4
    label_time_limit: float = 20.0  # SCIP CPU seconds on the MILP per labelled (and validation) map
    best_time_limit: float = 20.0  # SCIP CPU seconds on the MILP per test map: its best-known cost
    label_jobs: int = 2
    data_dir: str = "data/path_planning"
    eval_split: Optional[EvalSplit] = None  # as MvcEnvConfig's


@dataclass
class S2VConfig:
    """The graph view: S2V-DQN (Dai, Khalil et al. 2017) with demonstrations (DQfD); copier_run.combinatorial.s2v
    documents each key (its S2VConfig, where ``learning_rate`` is ``lr``)."""

    embed_dim: int = 64
    rounds: int = 5  # structure2vec message-passing rounds T
    reg_hidden: int = 32  # the Q-head's hidden ReLU layer
    msg_scale: str = "mean_degree"  # message weight: mean_degree (1 / mean degree) or unit (the paper's 1)
    learning_rate: float = 1e-4
    batch_size: int = 64  # agent transitions per update
    demo_batch_size: int = 32  # demonstration transitions per update
    n_step: int = 2
    target_every: int = 1000  # updates between target-network refreshes
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_steps: int = 10_000  # updates over which epsilon decays
    buffer_size: int = 50_000  # agent replay capacity (transitions)
    warmup_episodes: int = 1000  # random-play episodes before the first update
    play_every: int = 10  # updates between bouts of play
    play_episodes: int = 10  # epsilon-greedy episodes per bout
    select_every: int = 300  # updates between validation scores (the best network is kept; 0 = off)
    margin: float = 0.8  # DQfD large-margin loss, in vertices
    demo_c: float = 0.2  # demonstration weight c / (1 + k * decay) in round k
    demo_decay: float = 0.05
    bc_lr: float = 1e-3  # behaviour cloning's learning rate
    grad_clip: float = 10.0  # max gradient norm per update (0 = off)
    steps_per_round: int = 2000  # DQN updates per co-training round
    bc_steps: int = 500  # gradient steps of behaviour cloning on the labelled covers (round 0)
    round_bc_steps: int = 0  # behaviour cloning steps on every demonstration so far, before each round's DQN (0 = none)


@dataclass
class RankNetConfig:
    """The ILP view: learned SCIP node selection (He, Daume, Eisner 2014), RankNet + DAgger."""

    hidden: list[int] = field(default_factory=lambda: [64, 64, 64])  # the original code; the paper: 2 layers
    learning_rate: float = 1e-3
    epochs: int = 50
    patience: int = 5  # early stopping on the validation graphs' pairs
    beta: float = 0.3  # DAgger: probability of the oracle's choice after the first pass
    passes: int = 2  # DAgger passes per round
    keep_start: bool = True  # the model a round starts from competes in the round's model selection


@dataclass
class ViewsConfig:
    """Which coordinates of the full state each view observes.

    ``split`` names a rule; explicit index lists ``a``, ``b`` (``c``, ``d``) give the coordinates
    each view *keeps* and override the rule.
    """

    split: str = "default"
    a: Optional[list[int]] = None
    b: Optional[list[int]] = None
    c: Optional[list[int]] = None
    d: Optional[list[int]] = None


@dataclass
class LearnerConfig:
    """One policy learner. ``algo`` picks the class; the rest are its hyper-parameters."""

    algo: str = "pg"
    n_steps: int = 256  # env steps per env per iteration (x n_envs = the batch)
    n_envs: int = 8
    learning_rate: float = 0.01
    gamma: float = 0.99
    gae_lambda: float = 1.0
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 10.0
    batch_size: int = 64  # PPO minibatch
    n_epochs: int = 10  # PPO epochs
    clip_range: float = 0.2  # PPO
    normalize_advantage: bool = True
    net_arch: list[int] = field(default_factory=lambda: [64, 32])
    activation: str = "tanh"
    log_std_init: float = 0.0
    ortho_init: bool = True
    #: ridge coefficient of the linear feature baseline (pg only)
    baseline_reg: float = 1e-5


#: LearnerConfig with every field optional and unset: what an env may change in any learner
LearnerOverrides = make_dataclass(
    "LearnerOverrides",
    [(f.name, f"Optional[{f.type}]", field(default=None)) for f in fields(LearnerConfig)],
)
LearnerOverrides.__module__ = __name__  # so that its string annotations resolve in this module


class ExchangeTo(str, Enum):
    worse = "worse"  # Algorithm 2: the better view's solution teaches the worse view
    both = "both"  # the original code: the better solution joins both views' demonstrations


@dataclass
class ExchangeConfig:
    mode: ExchangeMode = ExchangeMode.interactive
    loss: AuxLoss = AuxLoss.kl
    to: ExchangeTo = ExchangeTo.worse  # combinatorial families only


@dataclass
class DiagnosticsConfig:
    """Theorem 2 of the paper: confidence 1 - sigma, policy description length in bits."""

    sigma: float = 0.05
    #: |pi| in bits; None counts 32 bits per parameter of the policy network
    policy_bits: Optional[float] = None


@dataclass
class RunConfig:
    #: typed by its group option's schema (schema/env: control or mvc, named in configs/env/*.yaml)
    env: Any = MISSING
    views: ViewsConfig = field(default_factory=ViewsConfig)
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    learner_a: Optional[LearnerConfig] = None
    learner_b: Optional[LearnerConfig] = None
    graph_learner: Optional[S2VConfig] = None  # env=mvc: the graph view's learner
    ilp_learner: Optional[RankNetConfig] = None  # env=mvc: the ILP view's learner
    milp_learner: Optional[RankNetConfig] = None  # env=path_planning: the MILP view's learner
    qcqp_learner: Optional[RankNetConfig] = None  # env=path_planning: the QCQP view's learner
    exchange: ExchangeConfig = field(default_factory=ExchangeConfig)
    diagnostics: DiagnosticsConfig = field(default_factory=DiagnosticsConfig)
    method: Method = Method.copier
    seed: int = 0
    #: the budget of one compared policy; copier and union split it across their views
    total_timesteps: int = 100_000
    lam: float = 0.1
    lam_schedule: LamSchedule = LamSchedule.constant
    lam_final: float = 0.0
    eval_episodes: int = 10
    eval_every: int = 10  # iterations between evaluations (the last iteration is always evaluated)
    checkpoint_every: int = 10  # iterations
    torch_threads: int = 1
    #: combinatorial families: a DAgger pass's budgeted SCIP solves made at once, one process each (its
    #: rankers and results do not depend on it; 1: in the run's own process)
    solve_jobs: int = 1
    results_dir: str = "results/runs"
    overwrite: bool = False
    quiet: bool = False
    logger: LoggerKind = LoggerKind.csv


#: keys that change how a run is reported or stored, not what it computes
RUNTIME_KEYS = ("overwrite", "quiet", "results_dir", "checkpoint_every", "torch_threads", "solve_jobs", "logger")


def _schema_fields(schema: type) -> dict[str, Any]:
    """Field name -> type of a schema dataclass, Optional[...] unwrapped."""
    # each schema's names resolve in its own module (families.register_family's schemas live in the user's;
    # LearnerOverrides has this module's __module__ for the same reason)
    hints = get_type_hints(schema)
    out = {}
    for f in fields(schema):
        t = hints[f.name]
        args = [a for a in get_args(t) if a is not type(None)]
        out[f.name] = args[0] if get_origin(t) is Union and len(args) == 1 else t
    return out


def unknown_keys(cfg: Any, schema: type = None, prefix: str = "") -> list[str]:
    """Dotted keys of a composed config that the schema does not have (``+foo=1`` adds them).

    Free-form mappings (``env.kwargs``) may hold any key; the ``hydra`` node is Hydra's own.
    """
    schema = schema or RunConfig
    known = _schema_fields(schema)
    if schema is RunConfig and "env" in cfg and cfg.env is not None:
        known["env"] = ENV_SCHEMAS[family_of(cfg)]
    out = []
    for key in cfg.keys() if hasattr(cfg, "keys") else []:
        name = f"{prefix}{key}"
        if key not in known:
            out.append(name)
            continue
        value = cfg[key] if not OmegaConf.is_missing(cfg, key) else None
        if is_dataclass(known[key]) and value is not None:
            out += unknown_keys(value, known[key], name + ".")
    return out


def bool_keys(schema: type = None, prefix: str = "") -> set[str]:
    """Dotted keys of every boolean in the schema (``overwrite``, ``learner.ortho_init``, ...)."""
    schema = schema or RunConfig
    out = set()
    for name, t in _schema_fields(schema).items():
        if t is bool:
            out.add(prefix + name)
        elif is_dataclass(t):
            out |= bool_keys(t, f"{prefix}{name}.")
    return out


#: each family's env schema
ENV_SCHEMAS = {Family.control.value: EnvConfig, Family.mvc.value: MvcEnvConfig,
               Family.path_planning.value: PathEnvConfig}
#: top-level keys and groups that belong to one family only (refused in the others)
FAMILY_KEYS = {
    # lam weighs the control families' auxiliary loss; the combinatorial ones weigh their
    # demonstrations by graph_learner.demo_c (MVC) and have no exchange modes (families.check_family_keys)
    Family.control.value: ("views", "learner", "learner_a", "learner_b", "lam", "lam_schedule", "lam_final",
                           "total_timesteps", "eval_episodes", "eval_every", "diagnostics", "exchange.mode",
                           "exchange.loss", "logger"),
    Family.mvc.value: ("graph_learner", "ilp_learner", "exchange.to"),
    Family.path_planning.value: ("milp_learner", "qcqp_learner", "exchange.to"),
}


#: the original code's node budget per MVC scale (cotrain-withRL.sh: 100, 200, 300, 400 nodes), and
#: experiment=mvc_smoke's small scale
MVC_NODE_BUDGETS = {"20-40": 20, "100-200": 100, "200-300": 200, "300-400": 300, "400-500": 400}


def mvc_node_budget(scale: str) -> int:
    """``${mvc_node_budget:${.scale}}`` in configs/env/mvc.yaml: a scale run alone gets its own budget."""
    if scale not in MVC_NODE_BUDGETS:
        raise ValueError(f"env.scale={scale}: choose one of {', '.join(MVC_NODE_BUDGETS)}")
    return MVC_NODE_BUDGETS[scale]


#: experiment=mvc_figure5's labels per scale: (labelled and validation CPU s, test CPU s, env.label_start).
#: 100-200's were made at 10 / 20 s from nothing (committed, and their labels beat pruned greedy); at
#: the larger scales 10 / 20 s labels lose to pruned greedy, and at 60 s a pruned-greedy start helps
#: at 200-300 but holds SCIP at the greedy cover at 400-500 (docs/mvc.md), so those take the env
#: defaults' 60 / 120 s and best_of (the better of SCIP's unstarted cover and pruned greedy's).
MVC_FIGURE5_LABELS = {"100-200": (10.0, 20.0, "none"),
                      "200-300": (60.0, 120.0, "best_of"), "300-400": (60.0, 120.0, "best_of"),
                      "400-500": (60.0, 120.0, "best_of")}
_LABEL_FIELDS = ("label_time_limit", "best_time_limit", "label_start")


def mvc_figure5_labels(scale: str, key: str) -> Any:
    """``${mvc_figure5_labels:${.scale},label_time_limit}`` (or best_time_limit, label_start) in
    configs/experiment/mvc_figure5.yaml: a scale run alone gets its own label settings."""
    if scale not in MVC_FIGURE5_LABELS:
        raise ValueError(f"env.scale={scale}: choose one of {', '.join(MVC_FIGURE5_LABELS)}")
    return MVC_FIGURE5_LABELS[scale][_LABEL_FIELDS.index(key)]


def load_saved(path) -> Any:
    """A run's saved config file over the current schema's defaults (its family's env schema
    included), so that a key added to the schema after the run was made reads as its default."""
    saved = OmegaConf.load(path)
    base = OmegaConf.structured(RunConfig)
    family = family_of(saved)
    if family in ENV_SCHEMAS:
        with open_dict(base):
            base.env = OmegaConf.structured(ENV_SCHEMAS[family])
    return OmegaConf.merge(base, saved)


def saved_config(path) -> dict:
    """:func:`load_saved`, resolved: what a rerun compares with its own config, so that a key added
    to the schema after the run was made (at its default) is no difference."""
    try:
        return OmegaConf.to_container(load_saved(path), resolve=True, enum_to_str=True)
    except Exception:  # a key the schema no longer has: compare as saved (and differ)
        return OmegaConf.to_container(OmegaConf.load(path))


def family_of(cfg: Any) -> str:
    """The experiment family of a composed (or reloaded) config; control runs before families existed."""
    fam = cfg.env.get("family", Family.control) if hasattr(cfg.env, "get") else Family.control
    return fam.value if isinstance(fam, Enum) else str(fam)


def register() -> None:
    """Make the schemas known to Hydra; ``configs/config.yaml`` names the root one in its defaults."""
    cs = ConfigStore.instance()
    # The root schema types every key but ``env``; each env group file names its family's schema.
    cs.store(name="run_schema", node=RunConfig)
    cs.store(group="schema/env", name="control", node=EnvConfig)
    cs.store(group="schema/env", name="mvc", node=MvcEnvConfig)
    cs.store(group="schema/env", name="path_planning", node=PathEnvConfig)
    # ${join:${ilp_learner.hidden}} -> "64x64x64": a list in a folder name (experiment=sweep_ilp's results_dir)
    if not OmegaConf.has_resolver("join"):
        OmegaConf.register_new_resolver("join", lambda xs: "x".join(str(x) for x in xs))
    if not OmegaConf.has_resolver("mvc_node_budget"):
        OmegaConf.register_new_resolver("mvc_node_budget", mvc_node_budget)
    if not OmegaConf.has_resolver("mvc_figure5_labels"):
        OmegaConf.register_new_resolver("mvc_figure5_labels", mvc_figure5_labels)
