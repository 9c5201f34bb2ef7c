"""Gridworld: the paper's synthetic environment (Migimatsu & Bohg 2022, Sec. V-A).

An agent in two rooms joined by a lockable door, a lockable chest in one room,
a key for each lock and a trophy. `domain.pddl` and `problem.pddl` beside this
file define it; `sampler` draws consistent (pre, post) state pairs of random
ground actions; `render` draws a state as an image with one box per object;
`dataset` writes them as gp_jax records (``python -m data_prep.gridworld``);
`experiment` trains and tests Oracle, DNF CE, Half DNF and DNF WCE
(``python -m experiments.gridworld``).
"""

from __future__ import annotations

from pathlib import Path

from gp_jax.pddl import Pddl
from gp_jax.pddl.evidence import BoxEvidence

HERE = Path(__file__).resolve().parent
DOMAIN_PATH = HERE / "domain.pddl"
PROBLEM_PATH = HERE / "problem.pddl"


#: Gridworld's effects state everything an action changes, closed under its axioms
#: (the brute-force test over every consistent state checks it), so the exact frame
#: rule is sound here.
FRAME = "closure"

#: What an image's boxes decide (docs/design.md §8). Every object is always drawn, so
#: there is no visibility to read. `in(x, p)` needs x's box to overlap p's: a thing
#: lies on its room's floor, in the chest's box or at the hand, and the agent in its
#: room; boxes apart by more than half a pixel rule `in` out. Nothing else is a
#: contact relation (`reachable` is where the agent stands: no pair of boxes).
BOX_EVIDENCE = BoxEvidence(visible=None, contact=("in",), margin=0.5)


def load_pddl() -> Pddl:
    """The Gridworld domain and problem, parsed and grounded, with the `closure` frame rule.

    An image shows no relation of an object to itself, so atoms over a repeated
    object are false constants (`distinct_arguments`), as in the paper.
    """
    return Pddl.load(DOMAIN_PATH, PROBLEM_PATH, frame=FRAME, distinct_arguments=True)


__all__ = ["BOX_EVIDENCE", "DOMAIN_PATH", "FRAME", "PROBLEM_PATH", "load_pddl"]
