"""`Pddl`: a domain plus a problem, resolved, grounded and ready to label.

The facade over three parts, each with one job: `gp_jax.pddl.resolve` builds
the ground tables (types, objects, propositions, actions, axioms) and checks
every name; `gp_jax.pddl.queries` answers per call (ground actions, labels,
costs); `gp_jax.pddl.simulate` runs complete states (`holds`, `apply`,
`successors`, `derive`).

Objects are the domain's constants followed by the problem's objects.
Propositions are every predicate over every tuple of objects that fits its
parameter types, in predicate order, then tuple order (first argument
slowest). With `distinct_arguments=True` (the vision domains) a tuple that
repeats an object is left out and such atoms are false constants. Ground
actions (calls) are written `name(a, b)`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Hashable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax.pddl import labels as lb
from gp_jax.pddl import syntax as sx
from gp_jax.pddl.calls import format_call, normalize_call, parse_call
from gp_jax.pddl.limits import PddlLimits
from gp_jax.pddl.queries import Queries
from gp_jax.pddl.resolve import ROOT_TYPE, TOTAL_COST, Action, DerivedRule, Tables, effect_literals
from gp_jax.pddl.simulate import Simulator
from gp_jax.pddl.syntax import PddlError
from gp_jax.pddl.tree import formula_text

__all__ = [
    "ROOT_TYPE",
    "TOTAL_COST",
    "Action",
    "DerivedRule",
    "Pddl",
    "PddlLimits",
    "format_call",
    "normalize_call",
    "parse_call",
]


def read_pddl_file(path: str | Path) -> str:
    """The text of a PDDL file: UTF-8, a leading byte-order mark dropped (editors on Windows
    write one); `PddlError` at the line and column of the first byte that is not UTF-8."""
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise PddlError(f"cannot read the PDDL file: {e.strerror or e}", str(path), 0, 0) from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        column = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise PddlError(
            f"byte 0x{data[e.start]:02x} is not UTF-8 (expected UTF-8 PDDL text)",
            str(path), line, column,
        ) from None  # fmt: skip


class Pddl:
    """A PDDL domain and problem: propositions, actions, axioms and their labels.

    Build with `Pddl.load(domain_path, problem_path)` or `Pddl.from_text(...)`.
    `volatile` names predicates whose truth can change without an action saying
    so (e.g. `visible`); `derived` names predicates whose truth follows from
    others through the axioms (e.g. `empty`). The frame rule carries neither.
    `frame` picks the frame rule of the post labels (`FRAMES`, docs/design.md §2):
    `stated` (default, sound when effects do not name everything an action
    changes) or `closure` (for domains whose effects are complete).
    Predicates defined by `(:derived ...)` rules join `derived`; in complete
    states they are the rules' stratified fixpoint (`derive`). `action_cost`
    reads `:action-costs`.
    `distinct_arguments` declares that no predicate ever holds of a repeated
    object (`touching(a, a)`): such atoms are then false constants instead of
    propositions, as in the paper's vision domains. The default is standard
    PDDL, where they are propositions like any other.
    `limits` (`PddlLimits`) bound how far the grounding may grow (propositions,
    ground actions, DNF terms, ground formula size); each is counted before the
    work is done, and a domain past one is refused with a `LimitError` (a
    `PddlError`) that points at the place and says how to raise it.
    """

    def __init__(
        self,
        domain: sx.DomainDef,
        problem: sx.ProblemDef,
        volatile: Iterable[str] = (),
        texts: tuple[str, str] = ("", ""),
        derived: Iterable[str] = (),
        frame: str = lb.FRAMES[0],
        distinct_arguments: bool = False,
        limits: PddlLimits | None = None,
    ):
        self.distinct_arguments = bool(distinct_arguments)
        if limits is not None and not isinstance(limits, PddlLimits):
            raise TypeError(f"limits must be a PddlLimits, got {type(limits).__name__}")
        self.limits: PddlLimits = limits if limits is not None else PddlLimits()
        # the PDDL text, so that a model's checkpoint can rebuild its domain
        self.texts: tuple[str, str] = (str(texts[0]), str(texts[1]))
        self._problem = problem
        self.domain_name = domain.name
        self.problem_name = problem.name
        t = self._tables = Tables(domain, problem, self.distinct_arguments, self.limits)
        self.objects: tuple[str, ...] = t.objects
        self.predicates: tuple[str, ...] = t.predicates
        self.metric: str | None = t.metric
        self.derived_rule_predicates: tuple[str, ...] = t.derived_rule_predicates
        self.derived_rules: tuple[DerivedRule, ...] = t.derived_rules
        self.actions: dict[str, Action] = t.actions
        self.propositions: tuple[str, ...] = t.propositions
        self.grounder = t.grounder
        self.closure: lb.AxiomClosure = t.closure

        if frame not in lb.FRAMES:
            raise ValueError(
                f"unknown frame rule {frame!r}: expected one of {', '.join(lb.FRAMES)}"
            )
        self.frame: str = frame
        self.volatile: tuple[str, ...] = t.predicate_names(volatile, "volatile")
        # Predicates defined by `(:derived ...)` rules are never carried either.
        self.derived: tuple[str, ...] = t.predicate_names(
            (*derived, *self.derived_rule_predicates), "derived"
        )
        volatile_mask = np.array([p in self.volatile for p in t.prop_predicates], dtype=bool)
        never_carried = volatile_mask | np.array(
            [p in self.derived for p in t.prop_predicates], dtype=bool
        )
        changed = {lit.atom.predicate for a in domain.actions for lit in effect_literals(a.effect)}
        # A volatile predicate changes without actions, and a derived one with the
        # predicates it follows from, so neither is static.
        self.static_predicates: tuple[str, ...] = tuple(
            p
            for p in self.predicates
            if p not in changed and p not in self.volatile and p not in self.derived
        )
        t.check_defined_statics(self.static_predicates, self.volatile)
        self._queries = Queries(t, frame, volatile_mask, never_carried, self.static_predicates)
        self._simulator = Simulator(t, self._queries.grounded)
        self._init = self.derive(t.resolve_init(problem.init))
        if problem.goal is not None:
            t.check_formula(problem.goal, {})
        # The labels depend on the rule as much as on the text.
        rule = json.dumps(self.label_rule, sort_keys=True)
        self.hash = hashlib.sha256("\0".join((*texts, rule)).encode()).hexdigest()

    # -- construction -------------------------------------------------------

    @classmethod
    def from_text(
        cls,
        domain_text: str,
        problem_text: str,
        volatile: Iterable[str] = (),
        domain_file: str = "<domain>",
        problem_file: str = "<problem>",
        derived: Iterable[str] = (),
        frame: str = lb.FRAMES[0],
        distinct_arguments: bool = False,
        limits: PddlLimits | None = None,
    ) -> Pddl:
        domain = sx.parse_domain(domain_text, domain_file)
        problem = sx.parse_problem(problem_text, problem_file)
        return cls(
            domain,
            problem,
            volatile,
            (domain_text, problem_text),
            derived,
            frame,
            distinct_arguments=distinct_arguments,
            limits=limits,
        )

    @classmethod
    def load(
        cls,
        domain_path: str | Path,
        problem_path: str | Path,
        volatile: Iterable[str] = (),
        derived: Iterable[str] = (),
        frame: str = lb.FRAMES[0],
        distinct_arguments: bool = False,
        limits: PddlLimits | None = None,
    ) -> Pddl:
        domain_text, problem_text = (read_pddl_file(p) for p in (domain_path, problem_path))
        return cls.from_text(
            domain_text,
            problem_text,
            volatile,
            str(domain_path),
            str(problem_path),
            derived=derived,
            frame=frame,
            distinct_arguments=distinct_arguments,
            limits=limits,
        )

    # -- tables (gp_jax.pddl.resolve) ----------------------------------------

    @property
    def static(self) -> np.ndarray:
        """bool [N]: propositions that no action can change, directly or through the axioms.

        Per proposition: `in(chest, room_b)` is static when no action can move a
        chest, though `in` is not a static predicate. A proposition changes when
        a ground effect of a typed call names it, or when it shares a ground
        axiom clause with one that changes (a ramification), unless its
        predicate is static (no effect names it at all: `is-tearable` in
        `torn -> is-tearable` constrains the action instead of changing).
        Volatile predicates are never static.
        """
        return self._queries.static

    @property
    def label_rule(self) -> dict[str, Any]:
        """What the labels depend on beside the PDDL text (recorded with records and models)."""
        rule: dict[str, Any] = {
            "frame": self.frame,
            "volatile": list(self.volatile),
            "derived": list(self.derived),
        }
        # Distinct arguments were the only semantics before standard PDDL became the
        # default: leaving the key out there keeps the hashes of existing records.
        if not self.distinct_arguments:
            rule["arguments"] = "standard"
        return rule

    @property
    def num_propositions(self) -> int:
        return len(self.propositions)

    def arity(self, predicate: str) -> int:
        return self._tables.arity(predicate)

    def objects_of(self, types: Sequence[str]) -> tuple[str, ...]:
        """The objects of any of the given types, in object order."""
        return self._tables.objects_of(types)

    def rule_binding(self, rule: int, args: Sequence[str]) -> tuple[int | None, dict[str, str]]:
        """(head proposition, binding) of a derived rule applied to `args`.

        The head is None where it is no proposition (a repeated object under
        `distinct_arguments`): such a rule can never make anything true. Rule
        bodies are evaluated on the lifted formula, never turned into a DNF
        (a `forall` over a disjunction, as in optical-telegraphs, would explode).
        """
        return self._tables.rule_binding(rule, args)

    def parameter_types(self, predicate: str) -> tuple[tuple[str, ...], ...]:
        """The types each argument of `predicate` may take (several for `either`)."""
        return self._tables.parameter_types(predicate)

    def object_type(self, obj: str) -> str:
        return self._tables.object_type(obj)

    def is_of_type(self, obj: str, type_name: str) -> bool:
        return self._tables.is_of_type(obj, type_name)

    def proposition_parts(self, n: int) -> tuple[str, tuple[str, ...]]:
        """(predicate, objects) of proposition n."""
        return self._tables.proposition_parts(n)

    def index(self, proposition: str) -> int:
        """Index of a proposition string such as `in(a, b)` (spaces optional)."""
        return self._tables.index(proposition)

    @property
    def initial_state(self) -> np.ndarray:
        """The problem's `:init` as a complete state, bool [N] (closed world)."""
        return self._init.copy()

    @property
    def goal(self) -> str | None:
        """The problem's goal formula as PDDL text (None when it has none)."""
        return None if self._problem.goal is None else formula_text(self._problem.goal)

    def format_literals(self, literals: Iterable[int]) -> list[str]:
        return lb.literal_names(literals, self.propositions)

    def formula(self, text: str, file: str = "<formula>") -> sx.Formula:
        """A ground PDDL formula such as `(in trophy hand)`, parsed and checked against the domain."""
        return self._tables.formula(text, file)

    # -- queries and labels (gp_jax.pddl.queries) -----------------------------

    def action_cost(self, call: str) -> int | float:
        """What a call adds to `total-cost` under `:metric minimize`; 1 without a metric."""
        return self._queries.action_cost(call)

    def ground(self, call: str) -> lb.GroundAction:
        """Grounded precondition DNF and conditional effect literals of a call."""
        return self._queries.ground(call)

    def action_calls(self) -> list[str]:
        """Every typed ground call whose precondition is satisfiable with the axioms.

        Raises `LimitError` before enumerating more typed calls than
        `limits.ground_actions`.
        """
        return self._queries.action_calls()

    def labels(self, call: str) -> lb.Labels:
        """Pre and post labels of a call as literal sets (computed once per call)."""
        return self._queries.labels(call)

    def partial_states(self, call: str) -> np.ndarray:
        """Label matrix of a call: bool [2, 2, N] = (pre | post, pos | neg, proposition)."""
        return self._queries.partial_states(call)

    def share_static(
        self,
        labels: np.ndarray,
        groups: Sequence[Hashable] | None = None,
        example_ids: Sequence[str] | None = None,
    ) -> np.ndarray:
        """Labels of many examples with static literals shared within each problem.

        ``labels``: bool [E, 2, 2, N] (`partial_states` per example); ``groups``: the
        problem of each example (None: one problem). Returns bool [E, 2, 2, N]; see
        `gp_jax.pddl.labels.share_static`.
        """
        return self._queries.share_static(labels, groups, example_ids)

    # -- simulation of complete states (gp_jax.pddl.simulate) -----------------

    def derive(self, state: Sequence[bool]) -> np.ndarray:
        """A complete state with its `(:derived ...)` propositions set by their rules.

        Whatever the state says of derived propositions is replaced by the stratified
        fixpoint: strata in order, each closed under its rules from all-false.
        """
        return self._simulator.derive(state)

    def is_applicable(self, state: Sequence[bool], call: str) -> bool:
        """Whether the call's precondition holds in a complete state bool [N]."""
        return self._simulator.is_applicable(state, call)

    def apply(self, state: Sequence[bool], call: str) -> np.ndarray:
        """Successor of a complete state bool [N]: conditions read before, deletes before adds.

        The precondition is not checked (use `is_applicable`); axioms are not applied;
        derived propositions are set by their rules (`derive`) before and after.
        An action with a `oneof` effect has no single successor: `apply` raises
        `PddlError` and `successors` lists them all.
        """
        return self._simulator.apply(state, call)

    def successors(self, state: Sequence[bool], call: str) -> np.ndarray:
        """Every possible successor of a complete state, one per `oneof` outcome: bool [S, N].

        As `apply` (conditions read before, deletes before adds, no axioms), for
        non-deterministic actions too; duplicates are removed.
        """
        return self._simulator.successors(state, call)

    def satisfies_axioms(self, state: Sequence[bool]) -> bool:
        return self.violated_axiom(state) is None

    def violated_axiom(self, state: Sequence[bool]) -> str | None:
        """Which ground axiom a complete state violates (None when it satisfies all)."""
        return self._simulator.violated_axiom(state)

    def holds(self, state: Sequence[bool], formula: str) -> bool:
        """Truth of a ground PDDL formula, e.g. `(in trophy hand)`, in a complete state."""
        return self._simulator.holds(state, formula)
