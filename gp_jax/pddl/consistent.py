"""The most likely state that obeys the domain: exact weighted MaxSAT (docs/design.md §8).

The classifier gives one probability per proposition. The decoder returns the complete
state that maximises the sum, over known propositions, of ``log p`` (true) or
``log(1 - p)`` (false), subject to every ground axiom clause (`Pddl.closure`) and to
the evidence: literals known for sure (box evidence, a static layout). Up to a constant
this is the sum of the logits of the propositions set true, so each known proposition
becomes one soft unit clause weighted by ``|logit|``, on the side of its sign.

Solver: PySAT's RC2 (core-guided, exact) over Glucose 4, in its stratified form: the
weights of a state take many distinct values, and plain RC2 can spend seconds on such an
instance (measured: 13 s on one random Gridworld vector that the stratified form solves in
2 ms). Weights are integers: ``round(|logit| * SCALE)`` after clamping ``p`` to
``[EPS, 1 - EPS]``. Each weight is off by at most ``0.5 / SCALE``, so the state found is
optimal to within ``N / SCALE`` in (clamped) log-likelihood; only ties closer than that can
be broken differently from the real-valued optimum.

Before the solver, exact reductions: a thresholded state that satisfies every clause is
returned as it is; propositions the axioms make equal or opposite (`a -> b` and `b -> a`)
become one variable weighted by the signed sum of their logits; the evidence decides its
propositions; a proposition that occurs in the remaining clauses with one sign only, and
whose weight does not pull the other way, takes that sign (a monotone literal); clauses
that share no undecided proposition are solved apart, and a part that the propositions'
own choices already satisfy needs no solver.

NumPy and the solver only: this module never imports JAX.
"""

from __future__ import annotations

import dataclasses
import weakref
from collections.abc import Mapping, Sequence

import numpy as np
from pysat.examples.rc2 import RC2Stratified
from pysat.formula import WCNF
from pysat.solvers import Solver

from gp_jax.pddl.domain import Pddl
from gp_jax.pddl.syntax import PddlError

#: Probabilities are clamped to [EPS, 1 - EPS]: no literal is ever certain from the model.
EPS = 1e-6
#: Integer weight per unit of logit (log-odds).
SCALE = 10**6
#: The SAT solver under RC2 and the feasibility check.
SAT_SOLVER = "g4"

#: What `evidence` may be for one state: nothing, proposition -> value, or bool [2, N].
Evidence = Mapping[str, bool] | np.ndarray | None


class InconsistentEvidence(PddlError):
    """The evidence contradicts the axioms (or itself); `literals` names the conflict."""

    def __init__(self, message: str, literals: Sequence[str] = ()):
        self.literals = tuple(literals)
        super().__init__(message, "<evidence>", 1, 1)


@dataclasses.dataclass(frozen=True)
class _Encoding:
    """The axiom clauses of one `Pddl` in solver form, built once per domain.

    `merged_*`: the same clauses over one representative per class of equivalent
    propositions (pairs of binary clauses `a -> b`, `b -> a`, e.g. `touching(a, b)` and
    `touching(b, a)`): proposition n equals `rep[n]`, negated where `flip[n]`.
    """

    clauses: tuple[tuple[int, ...], ...]  # DIMACS literals: n + 1 true, -(n + 1) false
    pos: np.ndarray  # int8 [K, N]: proposition occurs positively in clause k
    neg: np.ndarray  # int8 [K, N]: proposition occurs negatively in clause k
    origins: tuple[str, ...]  # [K]
    rep: np.ndarray  # int [N]
    flip: np.ndarray  # bool [N]
    merged_clauses: tuple[tuple[int, ...], ...]  # [K'] over representatives
    merged_pos: np.ndarray  # bool [K', N]
    merged_neg: np.ndarray  # bool [K', N]


_ENCODINGS: weakref.WeakKeyDictionary[Pddl, _Encoding] = weakref.WeakKeyDictionary()


def _dimacs(lit: int) -> int:
    return lit + 1 if lit >= 0 else -(~lit + 1)


def _matrices(clauses: Sequence[Sequence[int]], n: int) -> tuple[np.ndarray, np.ndarray]:
    """DIMACS clauses [K] -> (pos, neg) int8 [K, N] occurrence matrices."""
    pos = np.zeros((len(clauses), n), dtype=np.int8)
    neg = np.zeros((len(clauses), n), dtype=np.int8)
    for k, c in enumerate(clauses):
        for d in c:
            (pos if d > 0 else neg)[k, abs(d) - 1] = 1
    return pos, neg


def _equivalences(clauses: Sequence[Sequence[int]], n: int) -> tuple[np.ndarray, np.ndarray]:
    """(rep int [N], flip bool [N]): classes of propositions that the binary clauses make
    equal or opposite. A class that would equal its own negation is left unmerged (the
    solver then finds the axioms unsatisfiable)."""
    binary = {frozenset(c) for c in clauses if len(set(c)) == 2}
    edges: dict[int, list[tuple[int, int]]] = {}
    for pair in binary:
        a, b = tuple(pair)
        if frozenset((-a, -b)) in binary:
            # a == not b: x_a xor x_b = 1 xor [a > 0] xor [b > 0]
            parity = 1 ^ (a > 0) ^ (b > 0)
            edges.setdefault(abs(a) - 1, []).append((abs(b) - 1, parity))
            edges.setdefault(abs(b) - 1, []).append((abs(a) - 1, parity))
    rep, flip = np.arange(n), np.zeros(n, dtype=bool)
    seen: set[int] = set()
    for start in sorted(edges):
        if start in seen:
            continue
        parity_of, stack, consistent = {start: 0}, [start], True
        while stack:
            x = stack.pop()
            for y, par in edges[x]:
                if y not in parity_of:
                    parity_of[y] = parity_of[x] ^ par
                    stack.append(y)
                elif parity_of[y] != parity_of[x] ^ par:
                    consistent = False
        seen |= set(parity_of)
        if consistent:
            for x, par in parity_of.items():
                rep[x], flip[x] = start, bool(par)
    return rep, flip


def _encoding(pddl: Pddl) -> _Encoding:
    enc = _ENCODINGS.get(pddl)
    if enc is None:
        n = pddl.num_propositions
        clauses = tuple(tuple(_dimacs(lit) for lit in c.literals) for c in pddl.closure.clauses)
        pos, neg = _matrices(clauses, n)
        rep, flip = _equivalences(clauses, n)
        merged: dict[tuple[int, ...], None] = {}
        for c in clauses:
            lits = tuple(
                dict.fromkeys(
                    (int(rep[abs(d) - 1]) + 1) * (1 if (d > 0) != flip[abs(d) - 1] else -1)
                    for d in c
                )
            )
            if not any(-d in lits for d in lits):  # an equivalence itself becomes a tautology
                merged[lits] = None
        merged_pos, merged_neg = _matrices(list(merged), n)
        enc = _Encoding(
            clauses=clauses,
            pos=pos,
            neg=neg,
            origins=tuple(c.origin for c in pddl.closure.clauses),
            rep=rep,
            flip=flip,
            merged_clauses=tuple(merged),
            merged_pos=merged_pos.astype(bool),
            merged_neg=merged_neg.astype(bool),
        )
        _ENCODINGS[pddl] = enc
    return enc


def _literal_text(pddl: Pddl, d: int) -> str:
    name = pddl.propositions[abs(d) - 1]
    return name if d > 0 else f"not {name}"


def _evidence_mask(pddl: Pddl, evidence: Evidence) -> np.ndarray:
    """Evidence of one state as bool [2 (pos | neg), N]."""
    n = pddl.num_propositions
    if evidence is None:
        return np.zeros((2, n), dtype=bool)
    if isinstance(evidence, Mapping):
        mask = np.zeros((2, n), dtype=bool)
        for prop, value in evidence.items():
            try:
                i = pddl.index(prop)
            except (KeyError, PddlError) as e:
                raise ValueError(f"evidence: {e}") from None
            mask[0 if value else 1, i] = True
    else:
        mask = np.asarray(evidence)
        if mask.shape != (2, n) or mask.dtype != bool:
            raise ValueError(
                f"evidence must be a mapping proposition -> bool or bool [2, {n}] (pos, neg), "
                f"got {mask.dtype} {mask.shape}"
            )
    both = np.flatnonzero(mask[0] & mask[1])
    if both.size:
        names = [pddl.propositions[i] for i in both]
        raise InconsistentEvidence(
            f"the evidence says both true and false of {', '.join(names)}",
            [*names, *(f"not {s}" for s in names)],
        )
    return mask


def _check_probs(pddl: Pddl, probs: np.ndarray) -> np.ndarray:
    p = np.asarray(probs, dtype=np.float64)
    if p.shape != (pddl.num_propositions,):
        raise ValueError(
            f"probs must be float [{pddl.num_propositions}] in `pddl.propositions` order, "
            f"got shape {p.shape}"
        )
    bad = np.flatnonzero(~np.isnan(p) & ((p < 0) | (p > 1)))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"probs must lie in [0, 1] (NaN for unknown): {pddl.propositions[i]} has {p[i]}"
        )
    return p


def _conflict(pddl: Pddl, enc: _Encoding, units: list[int]) -> InconsistentEvidence:
    """Why the clauses and the evidence units have no model: a minimal set of units."""
    with Solver(name=SAT_SOLVER, bootstrap_with=enc.clauses) as sat:
        if not sat.solve():
            return InconsistentEvidence(
                f"the axioms of domain '{pddl.domain_name}' have no model at all"
            )
        assert not sat.solve(assumptions=units)
        core = list(sat.get_core() or units)
        # Shrink the core to a minimal one: drop each literal the rest still refute.
        for d in list(core):
            rest = [e for e in core if e != d]
            if not sat.solve(assumptions=rest):
                core = rest
    names = [_literal_text(pddl, d) for d in sorted(core, key=abs)]
    return InconsistentEvidence(
        f"the evidence contradicts the axioms of domain '{pddl.domain_name}': "
        f"{', '.join(names)} cannot hold together",
        names,
    )


def most_likely_state(pddl: Pddl, probs: np.ndarray, *, evidence: Evidence = None) -> np.ndarray:
    """The most likely complete state that satisfies the axioms and the evidence.

    Args:
      pddl: the domain and problem.
      probs: float [N] in `pddl.propositions` order; NaN means unknown (no weight).
      evidence: None, a mapping proposition string -> bool, or bool [2, N] (pos, neg):
        literals fixed true or false.

    Returns:
      bool [N], maximising sum of log p (true) / log(1 - p) (false) over the known
      propositions subject to every ground axiom clause and the evidence.

    Raises:
      InconsistentEvidence: the evidence contradicts itself or the axioms; the message
        names a minimal set of conflicting literals.
    """
    enc = _encoding(pddl)
    p = _check_probs(pddl, probs)
    ev = _evidence_mask(pddl, evidence)
    known = ~np.isnan(p)
    q = np.clip(np.where(known, p, 0.5), EPS, 1 - EPS)
    logit = np.log(q) - np.log1p(-q)
    # Each proposition on its own: the sign of its logit, or what the evidence says.
    state = (logit > 0) & known
    state[ev[0]] = True
    state[ev[1]] = False
    if not enc.clauses or _satisfies(enc, state[None])[0].all():
        # Every soft clause is satisfied and the evidence holds: nothing can do better.
        return state
    try:
        return _solve(enc, logit, known, ev)
    except _Infeasible:
        raise _conflict(pddl, enc, _units(ev)) from None


class _Infeasible(Exception):
    """The clauses and the evidence have no model (named by `_conflict`)."""


def _solve(enc: _Encoding, logit: np.ndarray, known: np.ndarray, ev: np.ndarray) -> np.ndarray:
    """The optimum over the merged clauses, spread back to every proposition: bool [N].

    A class of equivalent propositions is one variable with the signed sum of its members'
    logits. The rest goes to the solver part by part: the objective is a sum over
    propositions, so clauses that share no undecided proposition are solved apart, exactly.
    """
    rep, flip = enc.rep, enc.flip
    merged_logit = np.zeros(len(logit))
    np.add.at(merged_logit, rep, np.where(known, np.where(flip, -logit, logit), 0.0))
    merged_known = np.zeros(len(logit), dtype=bool)
    merged_known[rep[known]] = True
    weights = np.rint(np.abs(merged_logit) * SCALE).astype(np.int64)
    weighted = merged_known & (weights > 0)
    prefer = merged_logit > 0
    merged_ev = np.zeros_like(ev)
    for side in (0, 1):
        members = np.flatnonzero(ev[side])
        true = (side == 0) != flip[members]
        merged_ev[0, rep[members[true]]] = True
        merged_ev[1, rep[members[~true]]] = True
    if (merged_ev[0] & merged_ev[1]).any():
        raise _Infeasible
    decided, value, alive = _simplify(enc, merged_ev, prefer, weighted)
    state = np.where(decided, value, prefer & weighted)
    for comp in _components(enc, decided, alive):
        clauses = [[d for d in enc.merged_clauses[k] if not decided[abs(d) - 1]] for k in comp]
        if all(any((d > 0) == state[abs(d) - 1] for d in c) for c in clauses):
            continue  # each proposition's own choice already satisfies this part
        props = sorted({abs(d) - 1 for c in clauses for d in c})
        wcnf = WCNF()
        wcnf.hard = clauses
        for i in props:
            if weighted[i]:
                wcnf.soft.append([i + 1 if prefer[i] else -(i + 1)])
                wcnf.wght.append(int(weights[i]))
        wcnf.nv = max(props) + 1
        wcnf.topw = int(sum(wcnf.wght)) + 1
        if wcnf.soft:
            with RC2Stratified(wcnf, solver=SAT_SOLVER) as rc2:
                model = rc2.compute()
        else:  # nothing to weigh: any model will do
            with Solver(name=SAT_SOLVER, bootstrap_with=clauses) as sat:
                model = sat.get_model() if sat.solve() else None
        if model is None:
            raise _Infeasible
        for d in model:
            if abs(d) - 1 in props:
                state[abs(d) - 1] = d > 0
    return state[rep] != flip


def _units(ev: np.ndarray) -> list[int]:
    """Evidence bool [2, N] as DIMACS unit literals."""
    return [int(i) + 1 for i in np.flatnonzero(ev[0])] + [
        -int(i) - 1 for i in np.flatnonzero(ev[1])
    ]


def _simplify(
    enc: _Encoding, ev: np.ndarray, prefer: np.ndarray, weighted: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact reductions of the merged clauses: (decided bool [N], value bool [N], alive [K']).

    The evidence decides its propositions and satisfies clauses. Then, repeatedly, a
    proposition that occurs in the remaining clauses with one sign only, and whose own
    weight does not pull the other way, takes that sign: it satisfies every clause it is
    in and loses nothing, so some optimal state agrees (a monotone literal). `alive`: the
    clauses left, none satisfied by a decided proposition.
    """
    pos, neg = enc.merged_pos.copy(), enc.merged_neg.copy()
    decided = ev[0] | ev[1]
    value = ev[0].copy()
    alive = ~((pos & ev[0]).any(axis=1) | (neg & ev[1]).any(axis=1))
    pos &= ~decided
    neg &= ~decided
    if (alive & ~(pos.any(axis=1) | neg.any(axis=1))).any():
        raise _Infeasible
    while True:
        p_occ, n_occ = pos[alive].any(axis=0), neg[alive].any(axis=0)
        up = p_occ & ~n_occ & (prefer | ~weighted)
        down = n_occ & ~p_occ & (~prefer | ~weighted)
        if not (up.any() or down.any()):
            return decided, value, alive
        value[up] = True
        decided |= up | down
        alive &= ~(pos[:, up].any(axis=1) | neg[:, down].any(axis=1))


def _components(enc: _Encoding, decided: np.ndarray, alive: np.ndarray) -> list[list[int]]:
    """The alive clauses in groups that share no undecided proposition: [[clause index]]."""
    parent: dict[int, int] = {}

    def root(x: int) -> int:
        while parent.setdefault(x, x) != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    ks = np.flatnonzero(alive).tolist()
    for k in ks:
        props = [abs(d) - 1 for d in enc.merged_clauses[k] if not decided[abs(d) - 1]]
        for i in props[1:]:
            parent[root(i)] = root(props[0])
    groups: dict[int, list[int]] = {}
    for k in ks:
        first = next(abs(d) - 1 for d in enc.merged_clauses[k] if not decided[abs(d) - 1])
        groups.setdefault(root(first), []).append(k)
    return list(groups.values())


def most_likely_states(
    pddl: Pddl,
    probs: np.ndarray,
    *,
    evidence: Evidence | Sequence[Evidence] | np.ndarray = None,
) -> np.ndarray:
    """`most_likely_state` for a batch: probs float [B, N] -> bool [B, N].

    `evidence`: None, one entry per state (a sequence of what `most_likely_state`
    takes), bool [B, 2, N], or one bool [2, N] for every state.
    """
    p = np.asarray(probs, dtype=np.float64)
    if p.ndim != 2:
        raise ValueError(f"probs must be float [B, {pddl.num_propositions}], got {p.shape}")
    if evidence is None:
        per: Sequence[Evidence] = [None] * len(p)
    elif isinstance(evidence, Mapping):
        raise ValueError("evidence for a batch must be one entry per state or bool [B, 2, N]")
    else:
        if isinstance(evidence, np.ndarray) and evidence.ndim == 2:
            evidence = np.broadcast_to(evidence, (len(p), *evidence.shape))
        per = evidence if not isinstance(evidence, np.ndarray) else list(evidence)
        if len(per) != len(p):
            raise ValueError(f"evidence has {len(per)} entries for {len(p)} states")
    out = np.zeros(p.shape, dtype=bool)
    for b in range(len(p)):
        out[b] = most_likely_state(pddl, p[b], evidence=per[b])
    return out


def _satisfies(enc: _Encoding, states: np.ndarray) -> np.ndarray:
    """Which clauses each state satisfies: bool [B, K]."""
    s = states.astype(np.int8)
    return ((s @ enc.pos.T) > 0) | (((1 - s) @ enc.neg.T) > 0)


def axiom_clauses(pddl: Pddl) -> tuple[tuple[int, ...], ...]:
    """The ground axiom clauses the decoder obeys, as DIMACS literals (``n + 1``: proposition
    n of `pddl.propositions` is true, ``-(n + 1)``: false), one tuple per clause: [K]."""
    return _encoding(pddl).clauses


def breaks_axioms(pddl: Pddl, states: np.ndarray) -> np.ndarray:
    """Whether each complete state breaks some ground axiom clause: bool [B, N] -> bool [B]."""
    s = np.asarray(states, dtype=bool)
    if s.ndim != 2 or s.shape[1] != pddl.num_propositions:
        raise ValueError(f"states must be bool [B, {pddl.num_propositions}], got {s.shape}")
    enc = _encoding(pddl)
    if not enc.clauses:
        return np.zeros(len(s), dtype=bool)
    return ~_satisfies(enc, s).all(axis=1)


def broken_clauses(pddl: Pddl, state: np.ndarray) -> list[str]:
    """The ground axiom clauses a complete state bool [N] breaks, as readable text ([] if none).

    Each entry reads ``not in(a, hand) or not in(b, hand)  (the axiom at FILE:LINE:COL with
    ?a=a, ?b=b)``.
    """
    s = np.asarray(state, dtype=bool)
    if s.shape != (pddl.num_propositions,):
        raise ValueError(f"state must be bool [{pddl.num_propositions}], got {s.shape}")
    enc = _encoding(pddl)
    if not enc.clauses:
        return []
    broken = np.flatnonzero(~_satisfies(enc, s[None])[0])
    return [
        " or ".join(_literal_text(pddl, d) for d in enc.clauses[k]) + f"  ({enc.origins[k]})"
        for k in broken.tolist()
    ]
