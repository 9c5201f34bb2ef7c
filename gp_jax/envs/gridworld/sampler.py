"""Gridworld state sampler: random (pre, post) state pairs for ground actions.

Following the paper (Sec. V-A): draw a ground action uniformly; draw s0 with
each changeable proposition true with probability ``p_true`` (0.05); set
s_pre = (s0 | pre+) - pre-, with pre+/pre- the action's pre label
(`Pddl.partial_states`); repair s_pre to a consistent state; s_post =
`Pddl.apply(s_pre, call)`.

*Consistent* means: the static layout of the problem's ``:init`` (where the
chest and the door are, which key matches which lock, what the door connects),
the domain's axioms (`Pddl.satisfies_axioms`), which include a well-formed scene:
the agent is in exactly one room and every movable thing in exactly one place
(with the layout fixed, the axioms admit exactly the enumerated states). The
repair is a projection: among the consistent states in which the action is
applicable, take one nearest to s_pre in Hamming distance (ties broken at
random). The consistent states of this domain are few (a few thousand), so they
are enumerated once. A sample whose action is applicable in no consistent state
(e.g. ``unlock(door, trophy)``: the trophy matches no lock) cannot be repaired:
it is rejected and counted, never emitted.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterator, Sequence

import numpy as np

from gp_jax.pddl import Pddl
from gp_jax.pddl.logic import prop_of

LOCK_STATES = ("open", "closed", "locked")


@dataclasses.dataclass(frozen=True)
class Sample:
    """One action instance: the call and its complete pre and post states."""

    call: str
    pre: np.ndarray  # bool [N]
    post: np.ndarray  # bool [N]
    flips: int  # propositions the repair changed in (s0 | pre+) - pre-


@dataclasses.dataclass
class Counts:
    """What the sampler did: samples emitted, rejected, and repaired propositions."""

    emitted: int = 0
    rejected: int = 0
    rejected_calls: dict[str, int] = dataclasses.field(default_factory=dict)
    flips: int = 0

    def as_dict(self) -> dict:
        return {
            "emitted": self.emitted,
            "rejected": self.rejected,
            "rejected_calls": dict(sorted(self.rejected_calls.items())),
            "mean_repair_flips": self.flips / max(1, self.emitted),
        }


def _objects(pddl: Pddl, type_name: str) -> list[str]:
    return [o for o in pddl.objects if pddl.is_of_type(o, type_name)]


def changeable_mask(pddl: Pddl, calls: Sequence[str]) -> np.ndarray:
    """Propositions that an effect of some call can change: bool [N].

    Finer than `Pddl.static` (which is per predicate): e.g. ``in(chest, room_b)``
    is never changed because only movable things are picked and placed.
    """
    mask = np.zeros(pddl.num_propositions, dtype=bool)
    for call in calls:
        for _cond, lit in pddl.ground(call).effects:
            mask[prop_of(lit)] = True
    return mask


def layout_evidence(pddl: Pddl) -> np.ndarray:
    """The static layout of ``:init`` as decoder evidence: bool [2 (pos | neg), N].

    Every proposition no call can change (`changeable_mask`) is fixed to its ``:init``
    value. With it, the states that satisfy the axioms are exactly `consistent_states`, so
    `gp_jax.pddl.consistent.most_likely_state(pddl, probs, evidence=layout_evidence(pddl))`
    picks the enumeration's most likely state.
    """
    layout = ~changeable_mask(pddl, pddl.action_calls())
    init = pddl.initial_state
    return np.stack([layout & init, layout & ~init])


def consistent_states(pddl: Pddl) -> np.ndarray:
    """Every consistent Gridworld state: bool [S, N].

    Enumerated from the scene's degrees of freedom: the agent's room, each
    movable's place (a room, a container, or the hand, which holds at most one),
    each lockable's state (open, closed, closed and locked), and where the agent
    stands (nowhere in particular, or at a portal or floor thing of its room).
    What is reachable follows: the thing stood at, what is held, and the
    contents of an open container stood at. The layout comes from ``:init``.
    """
    init = pddl.initial_state
    idx = pddl.index
    agent = _objects(pddl, "actor")[0]
    hand = _objects(pddl, "gripper")[0]
    rooms = _objects(pddl, "location")
    movables = _objects(pddl, "movable")
    containers = _objects(pddl, "container")
    lockables = _objects(pddl, "lockable")
    portals = _objects(pddl, "portal")
    places = [*rooms, *containers, hand]
    calls = pddl.action_calls()
    layout = ~changeable_mask(pddl, calls)
    base = np.where(layout, init, False)

    def room_of(x: str) -> list[str]:
        return [r for r in rooms if init[idx(f"in({x}, {r})")]]

    out: list[np.ndarray] = []
    for agent_room in rooms:
        for where in itertools.product(places, repeat=len(movables)):
            if sum(p == hand for p in where) > 1:
                continue
            for locks in itertools.product(LOCK_STATES, repeat=len(lockables)):
                s = base.copy()
                s[idx(f"in({agent}, {agent_room})")] = True
                for m, p in zip(movables, where, strict=True):
                    s[idx(f"in({m}, {p})")] = True
                for lk, st in zip(lockables, locks, strict=True):
                    s[idx(f"closed({lk})")] = st != "open"
                    s[idx(f"locked({lk})")] = st == "locked"
                floor = [x for x in portals + containers if agent_room in room_of(x)]
                floor += [m for m, p in zip(movables, where, strict=True) if p == agent_room]
                held = [m for m, p in zip(movables, where, strict=True) if p == hand]
                for target in [None, *floor]:
                    t = s.copy()
                    reach = set(held)
                    if target is not None:
                        reach.add(target)
                        if target in containers and not t[idx(f"closed({target})")]:
                            reach |= {
                                m for m, p in zip(movables, where, strict=True) if p == target
                            }
                    for x in reach:
                        t[idx(f"reachable({x})")] = True
                    out.append(t)
    return np.stack(out)


class StateSampler:
    """Draws consistent (pre, post) state pairs of random ground actions.

    Args:
      pddl: the Gridworld domain and problem (`gp_jax.envs.gridworld.load_pddl()`).
      p_true: probability that a changeable proposition is true in s0.
    """

    def __init__(self, pddl: Pddl, p_true: float = 0.05):
        self.pddl = pddl
        self.p_true = p_true
        self.calls: list[str] = pddl.action_calls()
        self.changeable = changeable_mask(pddl, self.calls)  # bool [N]
        self.states = consistent_states(pddl)  # bool [S, N]
        self._init = pddl.initial_state
        self._applicable: dict[str, np.ndarray] = {}
        self.counts = Counts()

    def applicable(self, call: str) -> np.ndarray:
        """Which consistent states the call's precondition holds in: bool [S].

        Evaluates the grounded precondition DNF on all states at once.
        """
        if call not in self._applicable:
            mask = np.zeros(len(self.states), dtype=bool)
            for term in self.pddl.ground(call).precondition:
                pos = [lit for lit in term if lit >= 0]
                neg = [~lit for lit in term if lit < 0]
                mask |= self.states[:, pos].all(axis=1) & ~self.states[:, neg].any(axis=1)
            self._applicable[call] = mask
        return self._applicable[call]

    @property
    def feasible_calls(self) -> list[str]:
        """Calls applicable in at least one consistent state."""
        return [c for c in self.calls if self.applicable(c).any()]

    def draw(self, rng: np.random.Generator, call: str | None = None) -> Sample | None:
        """One sample, or None (counted in `counts.rejected`) when it cannot be repaired."""
        if call is None:
            call = self.calls[rng.integers(len(self.calls))]
        labels = self.pddl.partial_states(call)  # [2, 2, N]
        # s0: changeable propositions true w.p. p_true, the layout as in :init.
        s0 = np.where(
            self.changeable, rng.random(self.pddl.num_propositions) < self.p_true, self._init
        )
        raw = (s0 | labels[0, 0]) & ~labels[0, 1]
        candidates = np.flatnonzero(self.applicable(call))
        if candidates.size == 0:
            self.counts.rejected += 1
            self.counts.rejected_calls[call] = self.counts.rejected_calls.get(call, 0) + 1
            return None
        dist = (self.states[candidates] != raw).sum(axis=1)
        nearest = candidates[dist == dist.min()]
        pre = self.states[nearest[rng.integers(nearest.size)]].copy()
        post = self.pddl.apply(pre, call)
        self.counts.emitted += 1
        self.counts.flips += int(dist.min())
        return Sample(call=call, pre=pre, post=post, flips=int(dist.min()))

    def samples(self, n: int, rng: np.random.Generator) -> Iterator[Sample]:
        """Yield n samples (rejected draws are counted and redrawn)."""
        emitted = 0
        while emitted < n:
            s = self.draw(rng)
            if s is not None:
                emitted += 1
                yield s
