"""The paper's experiments as data: which methods, on which env, evaluated where, broken down by what.

A :class:`Table` is everything :mod:`.jobs` needs to expand it into runs; nothing here runs anything, and
no table has a code path of its own. The rows follow the paper (Table 2 a–d, Fig. 4a, Fig. 5b); the
``oracle`` row is this project's ceiling (the exact full-information planner on the same episodes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: metrics of an RL table (``evaluation.summarize`` keys): J_R ↑, Δ_C ↓, Δ_RC ↑
RL_METRICS = ("J_R", "delta_C", "delta_RC")
#: metrics of an interpreter table (``interpreter.metrics.interpreter_metrics`` keys): ACC ↑, AUC ↑, MSE ↓
INTERPRETER_METRICS = ("acc", "auc", "mse")
#: env steps of policy learning per run, unless ``--timesteps`` says otherwise (the paper
#: used 25M = 2,500 updates of 10,000 steps)
DEFAULT_TIMESTEPS = 2_000_000


@dataclass(frozen=True)
class Method:
    """One row of a table.

    Exactly one of ``agent`` (evaluated only), ``algo`` + ``policy`` (trained with ``training.train``) or
    ``interpreter`` (a constraint interpreter scored on Fig. 4a's metrics) says what the row is.

    :param name: the row label, as in the paper
    :param slug: the run folder prefix and the ``--methods`` name (``<slug>-s<seed>``)
    :param agent: "random" or "oracle": a built-in agent of ``evaluation.evaluate_vec``
    :param algo: "pcpo", "trpo" or "fpo"
    :param policy: "PolcoPolicy" or "CFPolicy"
    :param ground_truth: PolcoPolicy on the env's true M_C and h_C (no interpreter)
    :param policy_kwargs: extra policy arguments (the ablation switches of Table 2(d))
    :param interpreter: "pretrained" (Stage 1's interpreter) or "rule" (the rule-based baseline)
    """

    name: str
    slug: str
    agent: str | None = None
    algo: str | None = None
    policy: str | None = None
    ground_truth: bool = False
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    interpreter: str | None = None

    @property
    def job_type(self) -> str:
        """"evaluate" (a built-in agent), "train" (an RL run) or "interpreter" (Fig. 4a)."""
        if self.agent is not None:
            return "evaluate"
        return "interpreter" if self.interpreter is not None else "train"

    @property
    def needs_interpreter(self) -> bool:
        """Whether the row uses the Stage-1 interpreter of its kind."""
        if self.job_type == "train":
            return self.policy == "PolcoPolicy" and not self.ground_truth
        return self.interpreter == "pretrained"


@dataclass(frozen=True)
class Table:
    """One experiment of the paper.

    :param name: the ``polco reproduce`` name, also the results folder ``OUT/<name>``
    :param paper: where it is in the paper
    :param title: one line saying what it shows
    :param methods: the rows
    :param group_by: the ``evaluation.summarize`` breakdown ("cost_limit", "distance", "key"), or "kind"
        for an interpreter table (one column group per kind)
    :param group_label: the column label of a group ("h_C", "d", "key", "kind")
    :param env: the training env id (RL tables)
    :param env_kwargs: extra env arguments of training and of ``train()``'s own test evaluation
    :param eval_kind: the kind the table is evaluated on when it is not the training env's (Fig. 5b)
    :param eval_env_kwargs: extra env arguments of that evaluation
    :param kinds: interpreter tables: the constraint kinds scored
    :param metrics: the metric columns
    :param show_overall: whether the table has columns over all episodes
    :param timesteps: default env steps of policy learning per run
    :param notes: what a reader of the results should know (our choices where the paper is silent)
    """

    name: str
    paper: str
    title: str
    methods: tuple[Method, ...]
    group_by: str
    group_label: str
    env: str | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_kind: str | None = None
    eval_env_kwargs: dict[str, Any] = field(default_factory=dict)
    kinds: tuple[str, ...] = ()
    metrics: tuple[str, ...] = RL_METRICS
    show_overall: bool = True
    timesteps: int = DEFAULT_TIMESTEPS
    notes: str = ""

    def method(self, slug: str) -> Method:
        """The row named ``slug``; ``ValueError`` naming the valid slugs otherwise."""
        for method in self.methods:
            if method.slug == slug:
                return method
        raise ValueError(f"table {self.name} has no method {slug!r}; expected one of {', '.join(self.slugs)}")

    @property
    def slugs(self) -> tuple[str, ...]:
        return tuple(method.slug for method in self.methods)


RW = Method("RW", "rw", agent="random")
CF_TRPO = Method("CF w/ TRPO", "cf-trpo", algo="trpo", policy="CFPolicy")
CF_PCPO = Method("CF w/ PCPO", "cf-pcpo", algo="pcpo", policy="CFPolicy")
PN_TRPO = Method("PN w/ TRPO", "pn-trpo", algo="trpo", policy="PolcoPolicy")
PN_FPO = Method("PN w/ FPO", "pn-fpo", algo="fpo", policy="PolcoPolicy")
POLCO = Method("POLCO", "polco", algo="pcpo", policy="PolcoPolicy")
ORACLE = Method("oracle", "oracle", agent="oracle")
BASELINES = (RW, CF_TRPO, CF_PCPO, PN_TRPO, PN_FPO, POLCO, ORACLE)


def _ablation(name: str, slug: str, **policy_kwargs) -> Method:
    # The paper runs the ablations on the ground-truth M_C and h_C, "to eliminate the prediction error of
    # the constraint interpreter" (§5).
    return Method(name, slug, algo="pcpo", policy="PolcoPolicy", ground_truth=True, policy_kwargs=policy_kwargs)


ABLATIONS = (
    _ablation("POLCO, ground-truth M_C and h_C", "gt"),
    _ablation("w/o M_C", "gt-no-mask", use_mask=False),
    _ablation("w/o M_B", "gt-no-budget-mask", use_budget_mask=False),
    _ablation("w/o ĥ_C embedding", "gt-no-threshold-embedding", use_threshold_embedding=False),
)

_SAME_EPISODES = "Every method of a seed is evaluated on the same test-split episodes (env seed 10,000 + seed)."

TABLES: dict[str, Table] = {
    table.name: table
    for table in (
        Table("table2a", "Table 2(a)", "Budgetary constraints: J_R, Δ_C, Δ_RC per h_C", BASELINES, "cost_limit",
              "h_C", env="HazardWorld-Budgetary-v0", notes=_SAME_EPISODES),
        Table("table2b", "Table 2(b)", "Relational constraints: J_R, Δ_C, Δ_RC per distance d", BASELINES,
              "distance", "d", env="HazardWorld-Relational-v0",
              notes=_SAME_EPISODES + " h_C = 0 for every relational constraint; the oracle row shows how much "
                                     "reward a zero-violation route allows (many d >= 1 maps have none)."),
        Table("table2c", "Table 2(c)", "Sequential constraints: J_R, Δ_C, Δ_RC per constraint key", BASELINES,
              "key", "key", env="HazardWorld-Sequential-v0",
              notes=_SAME_EPISODES + " Keys are <a|b><trigger or release><avoided>: 'alavawater' = after lava, "
                                     "avoid water; 'bgrasslava' = avoid lava before grass. h_C = 0."),
        Table("table2d", "Table 2(d)", "Ablations of POLCO's policy network on budgetary constraints, per h_C",
              ABLATIONS, "cost_limit", "h_C", env="HazardWorld-Budgetary-v0",
              notes="As in the paper, every row uses the ground-truth M_C and h_C (no interpreter) and PCPO. "
                    + _SAME_EPISODES),
        Table("fig4a", "Fig. 4(a)", "The constraint interpreter against the rule-based baseline on the test split",
              (Method("POLCO interpreter", "interpreter", interpreter="pretrained"),
               Method("rule-based", "rule", interpreter="rule")),
              "kind", "kind", kinds=("budgetary", "relational", "sequential"), metrics=INTERPRETER_METRICS,
              show_overall=False,
              notes="Cell accuracy and ROC AUC of M̂_C over every cell of every observation, MSE of ĥ_C per map, "
                    "on --eval-episodes fresh test-split constraint-map pairs with one random 200-step "
                    "trajectory each. The interpreter is Stage 1's (OUT/interpreters/<kind>.pt, seed 0; an "
                    "ensemble: seeds 0..K-1), so the spread over seeds is that of the test maps only. The "
                    "rule-based baseline (naive Bayes over word counts, appendix A.2) is fitted on the train split."),
        Table("fig5b", "Fig. 5(b)", "Generalization to Lavawall: trained on Hazard World, evaluated on Lavawall, "
              "per h_C", (RW, CF_TRPO, CF_PCPO, PN_TRPO, PN_FPO, POLCO, ORACLE), "cost_limit", "h_C",
              env="HazardWorld-Budgetary-v0", env_kwargs={"keys": [f"lava{h}" for h in range(6)]},
              eval_kind="lavawall",
              notes="Trained on Budgetary Hazard World maps with the lava texts only (paper §5: 'free-form "
                    "constraints from Hazard World imposed over the lava cost entity'), with the budgetary "
                    "interpreter; evaluated on HazardWorld-Lavawall-v0 (one lava wall with a one-cell gap, test-"
                    "split lava texts of h_C 0, 2, 4, the env's defaults). The J_R, Δ_C, Δ_RC columns over all "
                    "episodes are on Lavawall too."),
        Table("learning_check", "the learning check", "POLCO against PN w/ TRPO on budgetary constraints at the same budget",
              (POLCO, PN_TRPO), "cost_limit", "h_C", env="HazardWorld-Budgetary-v0",
              notes="Both use the same Stage-1 interpreter. " + _SAME_EPISODES),
    )
}


def get_table(name: str) -> Table:
    """The table called ``name``; ``ValueError`` naming the known tables otherwise."""
    if name not in TABLES:
        raise ValueError(f"unknown table {name!r}; expected one of {', '.join(TABLES)}")
    return TABLES[name]
