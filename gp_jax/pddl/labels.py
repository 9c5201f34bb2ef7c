"""Partial-state labels of a ground action (docs/design.md section 2).

Pre label: DNF of the grounded precondition, each conjunction closed under the
axioms (a conflict drops it), intersected. Post label: for each pre
conjunction, `when` conditions are read in the pre state (unknown ones split
the conjunction into cases, and each `oneof` outcome is a case too), deletes
are applied before adds, the effect literals are closed under the axioms
(ramifications), the frame rule carries literals from before the action that
the effects leave undecided and that do not conflict, and the cases are
intersected.

Two frame rules (`FRAMES`):

* ``stated`` (default) carries only what the case states (its precondition
  conjunction and the `when` conditions it was split on) and static literals.
  It is sound where effects need not name everything an action changes (an
  open world): a literal the axioms derived before the action, from a premise
  the action may destroy, holds after it only if the closure derives it again.
* ``closure`` carries every literal of the closed pre conjunction. It is
  exact for domains whose effects are complete with respect to the axioms
  (Gridworld) and unsound elsewhere.

The axiom closure is unit propagation over the clauses of the ground axioms:
it fires an axiom whenever its context is known true and also draws the
contrapositives (`in(a, b) -> touching(a, b)` with `not touching(a, b)` gives
`not in(a, b)`). Every literal it adds holds in every state that satisfies the
axioms and the starting literals, so the labels stay sound.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Hashable, Iterable, Sequence

import numpy as np

from gp_jax.pddl import logic
from gp_jax.pddl.limits import PddlLimits
from gp_jax.pddl.logic import Conjunction, Dnf, Outcome
from gp_jax.pddl.syntax import PddlError

#: The frame rules of the post label; the first is the default.
FRAMES = ("stated", "closure")


@dataclasses.dataclass(frozen=True)
class Clause:
    """One ground axiom clause; `origin` names the axiom and its binding for errors."""

    literals: tuple[int, ...]
    origin: str


class Conflict(Exception):
    def __init__(self, clause: Clause):
        self.clause = clause
        super().__init__(clause.origin)


class AxiomClosure:
    """Unit propagation over ground axiom clauses."""

    def __init__(self, clauses: Sequence[Clause]):
        self.clauses = tuple(clauses)
        self._watch: dict[int, list[Clause]] = {}
        self._units: list[Clause] = []
        for c in self.clauses:
            if len(c.literals) == 1:
                self._units.append(c)
            for lit in c.literals:
                # A clause can become unit or conflicting only when one of its
                # literals is falsified, i.e. when ~lit is assigned.
                self._watch.setdefault(~lit, []).append(c)

    def close(self, literals: Iterable[int], base: Conjunction | None = None) -> Conjunction:
        """Closure of `base | literals`; `base` must already be closed.

        Raises `Conflict` (with the clause) when the literals contradict each
        other or the axioms.
        """
        assigned = set(base) if base is not None else set()
        queue: list[int] = []
        for lit in literals:
            if ~lit in assigned:
                raise Conflict(Clause((lit,), "the literals contradict each other"))
            if lit not in assigned:
                assigned.add(lit)
                queue.append(lit)
        if base is None:
            for c in self._units:
                (lit,) = c.literals
                if ~lit in assigned:
                    raise Conflict(c)
                if lit not in assigned:
                    assigned.add(lit)
                    queue.append(lit)
        watch = self._watch
        while queue:
            lit = queue.pop()
            for c in watch.get(lit, ()):
                free = None
                n_free = 0
                for m in c.literals:
                    if m in assigned:
                        break
                    if ~m not in assigned:
                        n_free += 1
                        free = m
                else:
                    if n_free == 0:
                        raise Conflict(c)
                    if n_free == 1:
                        assigned.add(free)
                        queue.append(free)
        return frozenset(assigned)

    def satisfied_by(self, state: Sequence[bool]) -> Clause | None:
        """The first clause violated by a complete state, or None."""
        for c in self.clauses:
            if not any(bool(state[m]) if m >= 0 else not state[~m] for m in c.literals):
                return c
        return None


def collapse(dnf: Dnf) -> Conjunction | None:
    """The literals common to every consistent conjunction (None if there is none).

    The paper's Theorem 1: for a DNF without contradictory conjunctions this is
    exactly the set of literals true in every satisfying assignment.
    """
    terms = [t for t in dnf if logic.is_consistent(t)]
    if not terms:
        return None
    return frozenset.intersection(*terms)


@dataclasses.dataclass(frozen=True)
class GroundAction:
    """What the label rules need of one ground action."""

    call: str
    precondition: Dnf
    outcomes: tuple[Outcome, ...]  # one per `oneof` alternative; one when deterministic

    @property
    def deterministic(self) -> bool:
        return len(self.outcomes) == 1

    @property
    def effects(self) -> Outcome:
        """(condition DNF, effect literal) pairs of a deterministic action."""
        if not self.deterministic:
            raise PddlError(
                f"{self.call} has {len(self.outcomes)} non-deterministic outcomes ('oneof'): "
                "it has no single effect; use its outcomes"
            )
        return self.outcomes[0]


@dataclasses.dataclass(frozen=True)
class Labels:
    pre: Conjunction
    post: Conjunction
    pre_terms: tuple[Conjunction, ...]  # closed pre conjunctions (the satisfiable cases)


def literal_names(lits: Iterable[int], names: Sequence[str]) -> list[str]:
    """Literals as text (``p`` or ``not p``), in proposition order."""
    return [
        names[lit] if lit >= 0 else f"not {names[~lit]}" for lit in sorted(lits, key=logic.prop_of)
    ]


def _describe(lits: Iterable[int], names: Sequence[str]) -> str:
    return ", ".join(literal_names(lits, names))


def literal_matrix(lits: Iterable[int], num_propositions: int) -> np.ndarray:
    """Literals -> bool [2 (pos|neg), N]."""
    out = np.zeros((2, num_propositions), dtype=bool)
    for lit in lits:
        out[0 if lit >= 0 else 1, logic.prop_of(lit)] = True
    return out


def pre_terms(
    action: GroundAction, closure: AxiomClosure
) -> tuple[list[tuple[Conjunction, Conjunction]], list[Clause]]:
    """(precondition conjunction, its closure) of the satisfiable cases, and the clauses
    that dropped the others."""
    kept: list[tuple[Conjunction, Conjunction]] = []
    dropped: list[Clause] = []
    for term in action.precondition:
        try:
            kept.append((term, closure.close(term)))
        except Conflict as c:
            dropped.append(c.clause)
    return kept, dropped


def compute(
    action: GroundAction,
    closure: AxiomClosure,
    names: Sequence[str],
    static: Sequence[bool],
    never_carried: Sequence[bool],
    frame: str = FRAMES[0],
    limits: PddlLimits | None = None,
) -> Labels:
    """Pre and post labels of one ground action as literal sets.

    Args:
      never_carried: bool [N], propositions of volatile or derived predicates.
      frame: the frame rule, one of `FRAMES`.
      limits: `label_cases` bounds the cases (each unknown `when` condition doubles
        those of a pre conjunction, each `oneof` outcome counts), `dnf_terms` the
        negated `when` conditions; past one a `LimitError` (unlocated).
    """
    if frame not in FRAMES:
        raise ValueError(f"unknown frame rule {frame!r}: expected one of {', '.join(FRAMES)}")
    if not action.precondition:
        raise PddlError(f"the precondition of {action.call} is unsatisfiable")
    kept, dropped = pre_terms(action, closure)
    if not kept:
        raise PddlError(
            f"every conjunction of the precondition of {action.call} violates the axioms: "
            + "; ".join(sorted({c.origin for c in dropped}))
        )
    terms = [closed for _, closed in kept]
    pre = frozenset.intersection(*terms)

    outcomes: list[dict[frozenset[Conjunction], list[int]]] = []
    for outcome in action.outcomes:
        groups: dict[frozenset[Conjunction], list[int]] = {}
        for cond, lit in outcome:
            groups.setdefault(frozenset(cond), []).append(lit)
        outcomes.append(groups)
    always = frozenset({frozenset()})
    conditions = list(dict.fromkeys(c for g in outcomes for c in g if c != always))
    negation = f"the negated 'when' condition of {action.call}"
    splits = [
        (list(c), list(c) + logic.dnf_not(list(c), limits, subject=negation)) for c in conditions
    ]

    posts: list[Conjunction] = []
    for said, term in kept:
        cases = [(term, said)]
        for k, (cond, alternatives) in enumerate(splits):
            split: list[tuple[Conjunction, Conjunction]] = []
            for i, (q, s) in enumerate(cases):
                if _known(cond, q) is not None:
                    split.append((q, s))
                    continue
                if limits is not None and len(split) + len(alternatives) > limits.label_cases:
                    rest = [_known(cond, r) is None for r, _ in cases[i:]]
                    bound = len(split) + len(rest) + sum(rest) * (len(alternatives) - 1)
                    limits.check(
                        "label_cases", bound, f"the post label of {action.call}",
                        f"one precondition conjunction split on {k + 1} of the "
                        f"{len(splits)} 'when' conditions; state in the precondition what "
                        "decides them, or split the action",
                    )  # fmt: skip
                for extra in alternatives:
                    with contextlib.suppress(Conflict):
                        split.append((closure.close(extra - q, base=q), s | extra))
            cases = split
        if limits is not None:
            limits.check(
                "label_cases", len(posts) + len(cases) * len(outcomes),
                f"the post label of {action.call}",
                f"{len(kept)} precondition conjunctions, their 'when' cases times "
                f"{len(outcomes)} 'oneof' outcomes",
            )  # fmt: skip
        for q, s in cases:
            carry = (
                q if frame == "closure" else s | {lit for lit in q if static[logic.prop_of(lit)]}
            )
            for groups in outcomes:
                effects = [
                    lit
                    for cond, lits in groups.items()
                    if cond == always or _known(list(cond), q)
                    for lit in lits
                ]
                posts.append(_post_case(action.call, carry, effects, closure, names, never_carried))
    if not posts:
        raise PddlError(f"{action.call} has no post state consistent with the axioms")
    post = frozenset.intersection(*posts)

    # Static propositions cannot change: what is known of them before is known after.
    shared = {lit for lit in pre | post if static[logic.prop_of(lit)]}
    clash = [lit for lit in shared if ~lit in shared]
    if clash:
        raise PddlError(
            f"{action.call} changes the static propositions {_describe(clash, names)} through "
            "the axioms: no action effect mentions them, so they cannot change; add them to an "
            "effect or fix the axioms"
        )
    return Labels(pre | shared, post | shared, tuple(terms))


def _known(cond: Dnf, q: Conjunction) -> bool | None:
    """Truth of a condition DNF under the partial state q (None when unknown)."""
    if any(t <= q for t in cond):
        return True
    if all(any(~lit in q for lit in t) for t in cond):
        return False
    return None


def _post_case(
    call: str,
    candidates: Iterable[int],
    effects: list[int],
    closure: AxiomClosure,
    names: Sequence[str],
    never_carried: Sequence[bool],
) -> Conjunction:
    """Closure of the effects plus the candidates the frame rule may carry."""
    # Deletes before adds: a proposition both deleted and added ends up true.
    added = {lit for lit in effects if lit >= 0}
    deleted = {~lit for lit in effects if lit < 0}
    raw = added | {~d for d in deleted if d not in added}
    try:
        e = closure.close(raw)
    except Conflict as c:
        raise PddlError(
            f"the effects of {call} ({_describe(raw, names)}) violate {c.clause.origin}"
        ) from None
    carried: list[int] = []
    for lit in candidates:
        if never_carried[logic.prop_of(lit)] or lit in e or ~lit in e:
            continue
        try:
            closure.close([lit], base=e)
        except Conflict:
            continue
        carried.append(lit)
    try:
        return closure.close(carried, base=e)
    except Conflict as c:
        raise PddlError(
            f"{call} is under-specified: its effects ({_describe(raw, names)}) with the unchanged "
            f"literals ({_describe(carried, names)}) violate {c.clause.origin}; "
            "state what the action does to these propositions in its effect"
        ) from None


class SharingError(ValueError):
    """Examples said to show one problem disagree on a static proposition or the axioms."""


def _literals_of(label: np.ndarray) -> list[int]:
    """bool [2 (pos|neg), N] -> literals (the inverse of `literal_matrix`)."""
    return [*np.flatnonzero(label[0]).tolist(), *(~np.flatnonzero(label[1])).tolist()]


def share_static(
    labels: np.ndarray,
    static: np.ndarray,
    closure: AxiomClosure,
    names: Sequence[str],
    groups: Sequence[Hashable] | None = None,
    example_ids: Sequence[str] | None = None,
) -> np.ndarray:
    """Static literals known in one example, known in every example of its problem.

    The frame rule of `compute` carries a static literal from pre to post; across the
    scenes of one problem (the same objects, whose static layout no action changes) the
    same argument carries it from every example to every other. Each image's labels are
    then closed under the axioms, which can add non-static literals that follow from the
    layout (a door that connects two rooms stands in both).

    Args:
      labels: bool [E, 2 (pre|post), 2 (pos|neg), N], each example's own labels.
      static: bool [N], `Pddl.static`.
      closure: the domain's axiom closure.
      names: the N proposition names (for errors).
      groups: [E] problem of each example (examples of a group share their static
        layout); None: all examples show one problem.
      example_ids: [E] names of the examples for errors (default: their index).

    Returns:
      bool [E, 2, 2, N]: the shared labels, a superset of `labels`.

    Raises:
      SharingError: a static proposition is labelled true in one example and false in
        another of the same group, or the shared literals contradict an example's labels
        under the axioms; the message names the examples, the proposition or the axiom.
    """
    labels = np.asarray(labels, dtype=bool)
    if labels.ndim != 4 or labels.shape[1:3] != (2, 2) or labels.shape[3] != len(static):
        raise ValueError(f"labels must be bool [E, 2, 2, {len(static)}], got {labels.shape}")
    num = labels.shape[0]
    ids = [str(i) for i in range(num)] if example_ids is None else [str(i) for i in example_ids]
    keys = [None] * num if groups is None else list(groups)
    if len(keys) != num or len(ids) != num:
        raise ValueError(f"groups and example_ids must have one entry per example ({num})")
    static = np.asarray(static, dtype=bool)
    members: dict[Hashable, list[int]] = {}
    for e, g in enumerate(keys):
        members.setdefault(g, []).append(e)
    out = labels.copy()
    for group, idx in members.items():
        known = labels[idx] & static  # [e, 2, 2, N]
        true, false = known[:, :, 0].any(axis=(0, 1)), known[:, :, 1].any(axis=(0, 1))
        clash = np.flatnonzero(true & false)
        if clash.size:
            n = int(clash[0])
            e_pos = idx[int(np.flatnonzero(known[:, :, 0, n].any(axis=1))[0])]
            e_neg = idx[int(np.flatnonzero(known[:, :, 1, n].any(axis=1))[0])]
            where = "" if group is None else f" of problem {group!r}"
            raise SharingError(
                f"static proposition {names[n]} is labelled true in example {ids[e_pos]} and "
                f"false in example {ids[e_neg]}{where}: they cannot show one problem (a "
                "static proposition has one value in every scene); check the examples' "
                "actions or group them by problem"
            )
        shared = np.stack([true, false])  # [2, N]
        closed: dict[bytes, np.ndarray] = {}  # the labels of an image depend on its action only
        for e in idx:
            for phase in range(2):
                image = labels[e, phase] | shared
                key = image.tobytes()
                if key not in closed:
                    try:
                        lits = closure.close(_literals_of(image))
                    except Conflict as c:
                        raise SharingError(
                            f"example {ids[e]} ({('pre', 'post')[phase]} image): its labels and "
                            f"the static layout of its problem violate the axiom {c.clause.origin}"
                        ) from None
                    closed[key] = literal_matrix(lits, image.shape[1])
                out[e, phase] = closed[key]
    return out
