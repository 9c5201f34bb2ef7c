"""The most likely state that obeys the domain: exact weighted MaxSAT (docs/design.md §8).

The classifier gives one probability per proposition. The decoder returns the complete
state that maximises the sum, over known propositions, of ``log p`` (true) or
``log(1 - p)`` (false), subject to every ground axiom clause (`Pddl.closure`) and to
the evidence: literals known for sure (box evidence, a static layout). Up to a constant
this is the sum of the logits of the propositions set true, so each known proposition
becomes one soft unit clause weighted by ``|logit|``, on the side of its sign.

Solver: PySAT's RC2 (core-guided, exact) over Glucose 4. Weights are integers:
``round(|logit| * SCALE)`` after clamping ``p`` to ``[EPS, 1 - EPS]``, so the state found
is optimal up to ``N / (2 * SCALE)`` in log-likelihood; only ties closer than that can be
broken differently from the real-valued optimum. A proposition that appears in no clause
and no evidence is set by its own sign; the solver sees the rest.

NumPy and the solver only: this module never imports JAX.
"""

from __future__ import annotations

import dataclasses
import weakref
from collections.abc import Mapping, Sequence

import numpy as np
from pysat.examples.rc2 import RC2
from pysat.formula import WCNF
from pysat.solvers import Solver

from gp_jax.pddl.domain import Pddl
from gp_jax.pddl.logic import prop_of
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
    """The axiom clauses of one `Pddl` in solver form, built once per domain."""

    clauses: tuple[tuple[int, ...], ...]  # DIMACS literals: n + 1 true, -(n + 1) false
    in_clause: np.ndarray  # bool [N]: the proposition occurs in some clause
    pos: np.ndarray  # int8 [K, N]: proposition occurs positively in clause k
    neg: np.ndarray  # int8 [K, N]: proposition occurs negatively in clause k
    origins: tuple[str, ...]  # [K]


_ENCODINGS: weakref.WeakKeyDictionary[Pddl, _Encoding] = weakref.WeakKeyDictionary()


def _dimacs(lit: int) -> int:
    return lit + 1 if lit >= 0 else -(~lit + 1)


def _encoding(pddl: Pddl) -> _Encoding:
    enc = _ENCODINGS.get(pddl)
    if enc is None:
        n = pddl.num_propositions
        clauses = pddl.closure.clauses
        pos = np.zeros((len(clauses), n), dtype=np.int8)
        neg = np.zeros((len(clauses), n), dtype=np.int8)
        for k, c in enumerate(clauses):
            for lit in c.literals:
                (pos if lit >= 0 else neg)[k, prop_of(lit)] = 1
        enc = _Encoding(
            clauses=tuple(tuple(_dimacs(lit) for lit in c.literals) for c in clauses),
            in_clause=(pos | neg).any(axis=0),
            pos=pos,
            neg=neg,
            origins=tuple(c.origin for c in clauses),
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
    weights = np.rint(np.abs(logit) * SCALE).astype(np.int64)
    # Each proposition on its own: the sign of its logit, or what the evidence says.
    state = (logit > 0) & known
    state[ev[0]] = True
    state[ev[1]] = False
    if not enc.clauses or _satisfies(enc, state[None])[0].all():
        # Every soft clause is satisfied and the evidence holds: nothing can do better.
        return state
    units = [
        *(np.flatnonzero(ev[0] & enc.in_clause) + 1),
        *-(np.flatnonzero(ev[1] & enc.in_clause) + 1),
    ]
    units = [int(d) for d in units]
    wcnf = WCNF()
    wcnf.hard = [list(c) for c in enc.clauses] + [[d] for d in units]
    free = np.flatnonzero(enc.in_clause & known & ~ev.any(axis=0) & (weights > 0))
    for i in free.tolist():
        wcnf.soft.append([i + 1 if logit[i] > 0 else -(i + 1)])
        wcnf.wght.append(int(weights[i]))
    wcnf.nv = pddl.num_propositions
    wcnf.topw = int(sum(wcnf.wght)) + 1
    with RC2(wcnf, solver=SAT_SOLVER) as rc2:
        model = rc2.compute()
    if model is None:
        raise _conflict(pddl, enc, units)
    for d in model:
        i = abs(d) - 1
        if i < len(state) and enc.in_clause[i]:
            state[i] = d > 0
    return state


def most_likely_states(
    pddl: Pddl,
    probs: np.ndarray,
    *,
    evidence: Evidence | Sequence[Evidence] | np.ndarray = None,
) -> np.ndarray:
    """`most_likely_state` for a batch: probs float [B, N] -> bool [B, N].

    `evidence`: None, one entry per state (a sequence of what `most_likely_state`
    takes), or bool [B, 2, N].
    """
    p = np.asarray(probs, dtype=np.float64)
    if p.ndim != 2:
        raise ValueError(f"probs must be float [B, {pddl.num_propositions}], got {p.shape}")
    if evidence is None:
        per: Sequence[Evidence] = [None] * len(p)
    elif isinstance(evidence, Mapping):
        raise ValueError("evidence for a batch must be one entry per state or bool [B, 2, N]")
    else:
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
