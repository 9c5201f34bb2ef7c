"""Small open worlds simulated behind PDDL domains (docs/design.md section 2, 'Soundness').

Each world has real states richer than its PDDL (hidden objects, free positions after a
move), a projection of a real state onto the complete PDDL state (the set of true
propositions) and, per PDDL action, every real successor the physical action can produce.
The domain text of each world is meant to be a true but incomplete description of it:
tests/test_pddl_open_world.py checks that before it trusts any label.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Iterator
from typing import Any, ClassVar

Cell = tuple[int, ...]  # grid coordinates, the height z last


class World:
    """A simulated world behind a PDDL domain."""

    name: ClassVar[str]
    domain: ClassVar[str]
    problem: ClassVar[str]
    derived: ClassVar[tuple[str, ...]] = ()
    # Predicates that moves change and that no effect names: without this they would be
    # static (named in no effect), and static literals are carried.
    volatile: ClassVar[tuple[str, ...]] = ()

    def states(self) -> list[Any]:
        """Every real state (hashable), in a fixed order."""
        raise NotImplementedError

    def true_propositions(self, state: Any) -> set[str]:
        """The projection: the propositions (as `Pddl.propositions` writes them) that hold."""
        raise NotImplementedError

    def successors(self, state: Any, action: str, args: tuple[str, ...]) -> set[Any]:
        """Every real state the physical action can lead to (empty: it cannot be done)."""
        raise NotImplementedError


def _pairs(names: tuple[str, ...]) -> Iterator[tuple[int, int]]:
    return ((i, j) for i, j in itertools.permutations(range(len(names)), 2))


# -- (1) a container that may hold things the problem does not name ------------------------

BINS_DOMAIN = """
(define (domain bins)
  (:requirements :strips :typing :negative-preconditions :quantified-preconditions
                 :equality :domain-axioms)
  (:types holder thing - object box - holder)
  (:constants hand - holder)
  (:predicates (in ?x - thing ?y - holder) (touching ?x - thing ?y - holder)
               (above ?x - thing ?b - box) (empty ?y - holder) (open ?b - box)
               (fits ?x - thing ?b - box))
  (:action pick
    :parameters (?x - thing)
    :precondition (and (empty hand) (forall (?b - box) (not (in ?x ?b))))
    :effect (in ?x hand))
  (:action drop
    :parameters (?x - thing)
    :precondition (in ?x hand)
    :effect (and (not (in ?x hand)) (not (touching ?x hand)) (empty hand)
                 (forall (?b - box) (and (not (above ?x ?b))
                                         (when (and (above ?x ?b) (not (open ?b)))
                                               (touching ?x ?b))))))
  (:action put-in
    :parameters (?x - thing ?b - box)
    :precondition (and (in ?x hand) (open ?b) (fits ?x ?b))
    :effect (and (in ?x ?b) (not (in ?x hand)) (not (touching ?x hand)) (empty hand)))
  (:action take-out
    :parameters (?x - thing ?b - box)
    :precondition (and (in ?x ?b) (not (empty ?b)) (open ?b) (empty hand))
    :effect (and (not (in ?x ?b)) (in ?x hand) (not (touching ?x ?b))))
  (:action dump
    :parameters (?b - box)
    :precondition (open ?b)
    :effect (empty ?b))
  (:action close
    :parameters (?b - box)
    :precondition (and (open ?b)
                       (or (empty hand) (forall (?x - thing) (not (above ?x ?b)))))
    :effect (not (open ?b)))
  (:action open
    :parameters (?b - box)
    :precondition (not (open ?b))
    :effect (open ?b))
  (:axiom :vars (?x - thing ?y - holder)
          :context (in ?x ?y) :implies (and (touching ?x ?y) (not (empty ?y))))
  (:axiom :vars (?x - thing ?y ?z - holder)
          :context (and (in ?x ?y) (not (= ?y ?z))) :implies (not (in ?x ?z)))
  (:axiom :vars (?x - thing ?b - box)
          :context (in ?x ?b) :implies (and (fits ?x ?b) (not (above ?x ?b))))
  (:axiom :vars (?x - thing) :context (touching ?x hand) :implies (in ?x hand))
  (:axiom :vars (?x - thing ?b - box) :context (above ?x ?b) :implies (in ?x hand)))
"""

BINS_PROBLEM = """
(define (problem one-box) (:domain bins) (:objects a c - thing b - box) (:init))
"""


@dataclasses.dataclass(frozen=True)
class Bin:
    """A real state of the container world; tuples are indexed like `HiddenContainer.things`."""

    loc: tuple[str, ...]  # "table", "hand" or "box" per named thing
    touch: tuple[bool, ...]  # touching the box (always when inside it)
    above: tuple[bool, ...]  # held over the box (only when in the hand)
    hidden: int  # things in the box that the problem does not name
    open: bool
    fits: tuple[bool, ...]  # fixed by the world: no action changes it


class HiddenContainer(World):
    """One box `b`, named things `a`, `c`, and up to `max_hidden` unnamed things in the box.

    The hand holds at most one thing and never an unnamed one (it would be seen). A thing
    that leaves the box or the hand has a free position: held over the box or not,
    leaning against it or not; dropped over the box it lands on it, or may fall in when
    the box is open and the thing fits. Taking a thing
    out may pull an unnamed one out with it; dumping the box empties it.
    """

    name = "hidden_container"
    domain = BINS_DOMAIN
    problem = BINS_PROBLEM
    derived = ("empty",)
    things = ("a", "c")

    def __init__(self, max_hidden: int = 1):
        self.max_hidden = max_hidden

    def _valid(self, s: Bin) -> bool:
        n = len(self.things)
        return (
            s.loc.count("hand") <= 1
            and all(s.touch[i] for i in range(n) if s.loc[i] == "box")
            and not any(s.above[i] for i in range(n) if s.loc[i] != "hand")
            and all(s.fits[i] for i in range(n) if s.loc[i] == "box")
        )

    def states(self) -> list[Bin]:
        n = len(self.things)
        flags = list(itertools.product([False, True], repeat=n))
        out = []
        for loc in itertools.product(["table", "hand", "box"], repeat=n):
            for touch, above, fits in itertools.product(flags, flags, flags):
                for hidden in range(self.max_hidden + 1):
                    for is_open in (False, True):
                        s = Bin(loc, touch, above, hidden, is_open, fits)
                        if self._valid(s):
                            out.append(s)
        return out

    def true_propositions(self, s: Bin) -> set[str]:
        props = set()
        for i, x in enumerate(self.things):
            if s.loc[i] == "hand":
                props |= {f"in({x}, hand)", f"touching({x}, hand)"}
            if s.loc[i] == "box":
                props.add(f"in({x}, b)")
            if s.touch[i]:
                props.add(f"touching({x}, b)")
            if s.above[i]:
                props.add(f"above({x}, b)")
            if s.fits[i]:
                props.add(f"fits({x}, b)")
        if "hand" not in s.loc:
            props.add("empty(hand)")
        if "box" not in s.loc and s.hidden == 0:
            props.add("empty(b)")
        if s.open:
            props.add("open(b)")
        return props

    def _moved(self, s: Bin, i: int, loc: str, touch: bool, above: bool) -> Bin:
        return dataclasses.replace(
            s,
            loc=_put(s.loc, i, loc),
            touch=_put(s.touch, i, touch or loc == "box"),
            above=_put(s.above, i, above),
        )

    def successors(self, s: Bin, action: str, args: tuple[str, ...]) -> set[Bin]:
        free = (False, True)
        if action in ("open", "close", "dump"):
            if s.open != (action != "open"):
                return set()
            if action == "open":
                return {dataclasses.replace(s, open=True)}
            if action == "close":  # the lid would hit a thing held over the box
                return set() if any(s.above) else {dataclasses.replace(s, open=False)}
            # Everything in the box falls out, unnamed things too, anywhere near the box.
            out = {dataclasses.replace(s, hidden=0)}
            for i in (i for i in range(len(self.things)) if s.loc[i] == "box"):
                out = {self._moved(t, i, "table", touch, False) for t in out for touch in free}
            return out
        i = self.things.index(args[0])
        if action == "pick":
            if "hand" in s.loc or s.loc[i] != "table":
                return set()
            return {self._moved(s, i, "hand", t, a) for t in free for a in free}
        if action == "drop":
            if s.loc[i] != "hand":
                return set()
            if not s.above[i]:
                return {self._moved(s, i, "table", t, False) for t in free}
            if s.open and s.fits[i]:  # it falls in, or bounces off the rim
                return {self._moved(s, i, w, w == "box", False) for w in ("box", "table")}
            return {self._moved(s, i, "table", True, False)}  # on the lid or the rim
        if action == "put-in":
            if s.loc[i] != "hand" or not s.open or not s.fits[i]:
                return set()
            return {self._moved(s, i, "box", True, False)}
        if action == "take-out":
            if s.loc[i] != "box" or not s.open or "hand" in s.loc:
                return set()
            # Lifted clear of the rim, over the box or not; an unnamed thing may come along.
            return {
                dataclasses.replace(self._moved(s, i, "hand", False, a), hidden=h)
                for a in free
                for h in range(s.hidden + 1)
            }
        raise ValueError(f"unknown action {action}")


def _put(values: tuple, i: int, value: Any) -> tuple:
    return (*values[:i], value, *values[i + 1 :])


# -- (2) objects whose position relative to the others is free after a move -----------------

BLOCKS_DOMAIN = """
(define (domain tabletop)
  (:requirements :strips :negative-preconditions :quantified-preconditions :equality
                 :domain-axioms)
  (:predicates (on ?x ?y) (above ?x ?y) (under ?x ?y) (touching ?x ?y) (next-to ?x ?y)
               (behind ?x ?y) (in-front ?x ?y) (held ?x))
  (:action pick
    :parameters (?x)
    :precondition (and (forall (?y) (not (held ?y))) (forall (?y) (not (on ?y ?x))))
    :effect (and (held ?x) (forall (?y) (not (on ?x ?y)))))
  (:action unstack
    :parameters (?x ?y)
    :precondition (and (on ?x ?y) (forall (?z) (not (held ?z))) (forall (?z) (not (on ?z ?x))))
    :effect (and (held ?x) (not (on ?x ?y))))
  (:action put-down
    :parameters (?x)
    :precondition (held ?x)
    :effect (and (not (held ?x)) (forall (?y) (and (not (on ?x ?y)) (not (above ?x ?y))))))
  (:action stack
    :parameters (?x ?y)
    :precondition (and (held ?x) (not (= ?x ?y)) (forall (?z) (not (on ?z ?y))))
    :effect (and (not (held ?x)) (on ?x ?y)))
  (:action put-beside
    :parameters (?x ?y)
    :precondition (and (held ?x) (not (= ?x ?y)) (forall (?z) (not (on ?y ?z))))
    :effect (and (not (held ?x)) (next-to ?x ?y)))
  (:action put-against
    :parameters (?x ?y)
    :precondition (and (held ?x) (not (= ?x ?y)) (forall (?z) (not (on ?y ?z))))
    :effect (and (not (held ?x)) (touching ?x ?y) (forall (?z) (not (on ?x ?z)))))
  (:axiom :vars (?x ?y) :context (on ?x ?y)
          :implies (and (above ?x ?y) (touching ?x ?y) (not (held ?x))))
  (:axiom :vars (?x ?y) :context (above ?x ?y) :implies (under ?y ?x))
  (:axiom :vars (?x ?y) :context (under ?y ?x) :implies (above ?x ?y))
  (:axiom :vars (?x ?y) :context (behind ?x ?y) :implies (in-front ?y ?x))
  (:axiom :vars (?x ?y) :context (in-front ?y ?x) :implies (behind ?x ?y))
  (:axiom :vars (?x ?y) :context (touching ?x ?y) :implies (touching ?y ?x))
  (:axiom :vars (?x ?y) :context (next-to ?x ?y) :implies (next-to ?y ?x))
  (:axiom :vars (?x ?y) :context (above ?x ?y)
          :implies (and (not (above ?y ?x)) (not (next-to ?x ?y)) (not (behind ?x ?y))
                        (not (behind ?y ?x))))
  (:axiom :vars (?x ?y) :context (behind ?x ?y)
          :implies (and (not (behind ?y ?x)) (not (next-to ?x ?y))))
  (:axiom :vars (?x ?y) :context (and (held ?x) (not (= ?x ?y))) :implies (not (held ?y)))
  (:axiom :vars (?x ?y ?z) :context (and (on ?x ?y) (not (= ?y ?z))) :implies (not (on ?x ?z)))
  (:axiom :vars (?x ?y ?z) :context (and (on ?x ?y) (not (= ?x ?z))) :implies (not (on ?z ?y))))
"""

BLOCKS_PROBLEM = """
(define (problem three) (:domain tabletop) (:objects a b c) (:init))
"""


def _touching(p: Cell, q: Cell) -> bool:
    return sum(abs(u - v) for u, v in zip(p, q, strict=True)) == 1


def _below(p: Cell) -> Cell:
    return (*p[:-1], p[-1] - 1)


class FreePositions(World):
    """Unit blocks a, b, c on a grid (column x, depth y, height z) under gravity.

    A real state is every block's cell and which block the hand holds (at most one,
    anywhere free, in the air too). The domain names the relations (above, under, next
    to, behind, in front, on, touching) but says nothing of where a picked block goes or
    where on the table a block is put down: every free cell is a successor. Put beside or
    against a block on the table, it lands anywhere on the table in that block's row, or
    anywhere on the table in contact with it.
    """

    name = "free_positions"
    domain = BLOCKS_DOMAIN
    problem = BLOCKS_PROBLEM
    derived = ("under", "in-front")
    volatile = ("behind",)  # no action can say where "behind" is (the grid has no room)
    blocks = ("a", "b", "c")
    shape = (3, 2, 3)

    def _cells(self) -> list[Cell]:
        return list(itertools.product(*(range(n) for n in self.shape)))

    def _supported(self, pos: tuple[Cell, ...], held: int | None) -> bool:
        # An unheld block stands on the table or on an unheld block.
        resting = {p for i, p in enumerate(pos) if i != held}
        return all(p[-1] == 0 or _below(p) in resting for p in resting)

    def states(self) -> list[tuple[tuple[Cell, ...], int | None]]:
        out = []
        for pos in itertools.permutations(self._cells(), len(self.blocks)):
            for held in (None, *range(len(self.blocks))):
                if self._supported(pos, held):
                    out.append((pos, held))
        return out

    def true_propositions(self, state: tuple[tuple[Cell, ...], int | None]) -> set[str]:
        pos, held = state
        props = set()
        if held is not None:
            props.add(f"held({self.blocks[held]})")
        for i, j in _pairs(self.blocks):
            p, q = pos[i], pos[j]
            x, y = self.blocks[i], self.blocks[j]
            if p[:2] == q[:2] and p[2] > q[2]:
                props |= {f"above({x}, {y})", f"under({y}, {x})"}
                if p[2] == q[2] + 1 and i != held:
                    props.add(f"on({x}, {y})")
            if _touching(p, q):
                props.add(f"touching({x}, {y})")
            if p[1:] == q[1:]:
                props.add(f"next-to({x}, {y})")
            if p[0] == q[0] and p[2] == q[2] and p[1] > q[1]:
                props |= {f"behind({x}, {y})", f"in-front({y}, {x})"}
        return props

    def successors(self, state, action: str, args: tuple[str, ...]) -> set:
        pos, held = state
        i = self.blocks.index(args[0])
        others = {p for k, p in enumerate(pos) if k != i}
        clear = (*pos[i][:-1], pos[i][-1] + 1) not in others
        if action in ("pick", "unstack"):
            j = None if action == "pick" else self.blocks.index(args[1])
            on_j = j is not None and pos[j] == _below(pos[i])
            if held is not None or not clear or (action == "unstack" and not on_j):
                return set()
            # Lifted anywhere: in place, over another block, beside or behind it.
            targets = [c for c in self._cells() if c not in others]
            return {(_put(pos, i, c), i) for c in targets}
        if action == "put-down":
            if held != i:
                return set()
            return {
                (_put(pos, i, c), None) for c in self._cells() if c[-1] == 0 and c not in others
            }
        if action == "stack":
            j = self.blocks.index(args[1])
            top = (*pos[j][:-1], pos[j][-1] + 1)
            if held != i or i == j or top in others or top[-1] >= self.shape[-1]:
                return set()
            return {(_put(pos, i, top), None)}
        if action in ("put-beside", "put-against"):
            j = self.blocks.index(args[1])
            if held != i or i == j or pos[j][-1] != 0:
                return set()
            near = _touching if action == "put-against" else lambda p, q: p[1:] == q[1:]
            floor = [c for c in self._cells() if c[-1] == 0 and c not in others]
            return {(_put(pos, i, c), None) for c in floor if near(c, pos[j])}
        raise ValueError(f"unknown action {action}")


# -- (3) attach and detach, push off and collide ---------------------------------------------

GLUE_DOMAIN = """
(define (domain glue)
  (:requirements :strips :negative-preconditions :quantified-preconditions :equality
                 :disjunctive-preconditions :domain-axioms :non-deterministic)
  (:predicates (on ?x ?y) (above ?x ?y) (under ?x ?y) (touching ?x ?y) (attached ?x ?y)
               (held ?x))
  (:action grasp
    :parameters (?x)
    :precondition (forall (?y) (not (held ?y)))
    :effect (held ?x))
  (:action release
    :parameters (?x)
    :precondition (held ?x)
    :effect (not (held ?x)))
  (:action try-attach
    :parameters (?x ?y)
    :precondition (and (held ?x) (touching ?x ?y) (not (attached ?x ?y)))
    :effect (and (attached ?x ?y) (oneof (held ?x) (not (held ?x)))))
  (:action detach
    :parameters (?x ?y)
    :precondition (and (held ?x) (attached ?x ?y) (forall (?z) (not (on ?z ?x)))
                       (forall (?z) (or (= ?z ?y) (not (attached ?x ?z)))))
    :effect (and (not (attached ?x ?y)) (not (attached ?y ?x))))
  (:action push-off
    :parameters (?x ?y)
    :precondition (and (on ?x ?y) (forall (?z) (not (above ?z ?x)))
                       (forall (?z) (not (attached ?x ?z))))
    :effect (not (on ?x ?y)))
  (:action collide
    :parameters (?x ?y)
    :precondition (and (held ?x) (not (= ?x ?y)) (not (touching ?x ?y))
                       (forall (?z) (not (on ?z ?x))) (forall (?z) (not (attached ?x ?z))))
    :effect (touching ?x ?y))
  (:action hold-over
    :parameters (?x ?y)
    :precondition (and (held ?x) (not (= ?x ?y)) (forall (?z) (not (on ?z ?x)))
                       (forall (?z) (not (on ?z ?y))) (forall (?z) (not (attached ?x ?z))))
    :effect (above ?x ?y))
  (:axiom :vars (?x ?y) :context (on ?x ?y)
          :implies (and (above ?x ?y) (touching ?x ?y) (not (held ?x))))
  (:axiom :vars (?x ?y) :context (above ?x ?y) :implies (and (under ?y ?x) (not (above ?y ?x))))
  (:axiom :vars (?x ?y) :context (under ?y ?x) :implies (above ?x ?y))
  (:axiom :vars (?x ?y) :context (touching ?x ?y) :implies (touching ?y ?x))
  (:axiom :vars (?x ?y) :context (attached ?x ?y)
          :implies (and (attached ?y ?x) (touching ?x ?y)))
  (:axiom :vars (?x ?y) :context (and (held ?x) (not (= ?x ?y))) :implies (not (held ?y)))
  (:axiom :vars (?x ?y ?z) :context (and (on ?x ?y) (not (= ?y ?z))) :implies (not (on ?x ?z)))
  (:axiom :vars (?x ?y ?z) :context (and (on ?x ?y) (not (= ?x ?z))) :implies (not (on ?z ?y))))
"""

GLUE_PROBLEM = """
(define (problem three) (:domain glue) (:objects a b c) (:init))
"""

Glue = tuple[tuple[Cell, ...], "int | None", frozenset[frozenset[int]]]


class AttachPush(World):
    """Blocks a, b, c in a vertical slice (column, height) under gravity, with glue.

    A real state is every block's cell, the held block (held in place: the hand holds a
    block where it could stand) and the glued pairs (glue needs contact). Detaching may
    pull the block anywhere or leave it in place; a block pushed off another lands anywhere
    outside that column; a block thrown at another lands anywhere against it; trying to
    glue a held block may make the hand let go of it. Held over a clear block, a block
    stands on it once released.
    """

    name = "attach_push"
    domain = GLUE_DOMAIN
    problem = GLUE_PROBLEM
    derived = ("under",)
    blocks = ("a", "b", "c")
    shape = (4, 3)

    def _cells(self) -> list[Cell]:
        return list(itertools.product(*(range(n) for n in self.shape)))

    @staticmethod
    def _standing(cell: Cell, occupied: set[Cell]) -> bool:
        return cell[-1] == 0 or _below(cell) in occupied

    def states(self) -> list[Glue]:
        out = []
        for pos in itertools.permutations(self._cells(), len(self.blocks)):
            occupied = set(pos)
            if not all(self._standing(p, occupied) for p in pos):
                continue
            contacts = map(frozenset, itertools.combinations(range(len(self.blocks)), 2))
            contacts = [c for c in contacts if _touching(*(pos[k] for k in c))]
            for held in (None, *range(len(self.blocks))):
                for n in range(len(contacts) + 1):
                    for glued in itertools.combinations(contacts, n):
                        out.append((pos, held, frozenset(glued)))
        return out

    def true_propositions(self, state: Glue) -> set[str]:
        pos, held, glued = state
        props = set()
        if held is not None:
            props.add(f"held({self.blocks[held]})")
        for i, j in _pairs(self.blocks):
            p, q = pos[i], pos[j]
            x, y = self.blocks[i], self.blocks[j]
            if p[0] == q[0] and p[1] > q[1]:
                props |= {f"above({x}, {y})", f"under({y}, {x})"}
                if p[1] == q[1] + 1 and i != held:
                    props.add(f"on({x}, {y})")
            if _touching(p, q):
                props.add(f"touching({x}, {y})")
            if frozenset((i, j)) in glued:
                props.add(f"attached({x}, {y})")
        return props

    def _landing(self, pos: tuple[Cell, ...], i: int) -> list[Cell]:
        """Free cells where block i (clear: nothing stands on it) can stand after leaving."""
        others = {p for k, p in enumerate(pos) if k != i}
        return [c for c in self._cells() if c not in others and self._standing(c, others)]

    def successors(self, state: Glue, action: str, args: tuple[str, ...]) -> set[Glue]:
        pos, held, glued = state
        i = self.blocks.index(args[0])
        j = self.blocks.index(args[1]) if len(args) > 1 else None
        clear = not any(q == (*pos[i][:-1], pos[i][-1] + 1) for q in pos)
        free = not any(i in g for g in glued)
        if action == "grasp":
            return set() if held is not None else {(pos, i, glued)}
        if action == "release":
            return set() if held != i else {(pos, None, glued)}
        if action == "try-attach":
            pair = frozenset((i, j))
            if held != i or i == j or not _touching(pos[i], pos[j]) or pair in glued:
                return set()
            # The glue holds; the hand may keep the block or let go of it.
            return {(pos, i, glued | {pair}), (pos, None, glued | {pair})}
        if action == "detach":
            pair = frozenset((i, j))
            if held != i or pair not in glued or not clear or any(i in g for g in glued - {pair}):
                return set()
            # Pulled free: anywhere, or left where it was.
            return {(_put(pos, i, c), held, glued - {pair}) for c in self._landing(pos, i)}
        if action == "push-off":
            on = pos[j] == _below(pos[i]) and held != i
            if i == j or not on or not clear or not free:
                return set()
            # Shoved off the column of the block below, it lands wherever it can stand.
            return {
                (_put(pos, i, c), held, glued) for c in self._landing(pos, i) if c[0] != pos[j][0]
            }
        if action == "collide":
            if held != i or i == j or _touching(pos[i], pos[j]) or not clear or not free:
                return set()
            # It ends against the other block, beside or on top of it.
            return {
                (_put(pos, i, c), held, glued)
                for c in self._landing(pos, i)
                if _touching(c, pos[j])
            }
        if action == "hold-over":
            top = (*pos[j][:-1], pos[j][-1] + 1)
            others = {p for k, p in enumerate(pos) if k != i}
            if held != i or i == j or not clear or not free or top in others:
                return set()
            return {(_put(pos, i, top), held, glued)}
        raise ValueError(f"unknown action {action}")


WORLDS: tuple[type[World], ...] = (HiddenContainer, FreePositions, AttachPush)
