"""The 20BN (Something-Something v2) environment: PDDL domain and template table.

`load_pddl()` reads the packaged `domain.pddl` and `problem.pddl` (objects hand,
a, b, c) with `visible` volatile and `empty`, `under`, `infront` derived; `templates` maps SSv2 records to ground calls.

The data: `ssv2` reads the Something-Something v2 label files and the Something-Else boxes,
`source` makes them a build's listing (`ssv2_listing`), `sample` generates a small data set
in their layouts; `paper` holds the paper's Table I figures, `report` the run's report and
its keyframe figures.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from gp_jax.pddl import Pddl
from gp_jax.pddl.evidence import BoxEvidence

#: The packaged PDDL files (for tools that want paths; `load_pddl` reads them as resources).
DOMAIN_PATH: Path = Path(__file__).with_name("domain.pddl")
PROBLEM_PATH: Path = Path(__file__).with_name("problem.pddl")

#: Predicates whose truth may change without an action saying so.
VOLATILE: tuple[str, ...] = ("visible",)

#: Predicates whose truth follows from others through the axioms: `empty` from `in`,
#: `under` and `infront` as the converses of `above` and `behind`. The frame rule
#: never carries them; the closure after the action derives them again where it can.
DERIVED: tuple[str, ...] = ("empty", "under", "infront")


#: What an image's boxes decide (docs/design.md §8): `visible(x)` iff x has a box; a
#: thing touches, is in, on or attached to another only if their boxes come within
#: `margin` pixels (of the frame the boxes are given in; 10 px is about 4% of a 240-px
#: Something-Something frame, room for loose annotations).
BOX_EVIDENCE = BoxEvidence(
    visible="visible", contact=("touching", "in", "on", "attached"), margin=10.0
)


def domain_text() -> str:
    """The packaged 20BN domain as PDDL text."""
    return resources.files(__package__).joinpath("domain.pddl").read_text(encoding="utf-8")


def problem_text() -> str:
    """The packaged 20BN problem (objects a, b, c) as PDDL text."""
    return resources.files(__package__).joinpath("problem.pddl").read_text(encoding="utf-8")


def load_pddl() -> Pddl:
    """The 20BN domain and problem, parsed, with `visible` volatile and the `stated` frame rule.

    `stated` because the domain is an open world: effects do not name everything an
    action changes (other things in a container, where a moved thing ends up).
    `distinct_arguments`: no relation holds of a thing and itself, so `touching(a, a)`
    is a false constant, not a proposition (151 propositions over hand, a, b, c).
    """
    return Pddl.from_text(
        domain_text(),
        problem_text(),
        volatile=VOLATILE,
        derived=DERIVED,
        frame="stated",
        distinct_arguments=True,
        domain_file="gp_jax/envs/twentybn/domain.pddl",
        problem_file="gp_jax/envs/twentybn/problem.pddl",
    )


def build_domain() -> Any:
    """The 20BN domain and its template map, as `gp_jax.data.build.build` takes them
    (``python -m data_prep.build_shards`` hands them over: the build knows no environment)."""
    from gp_jax.data.build import Domain
    from gp_jax.envs.twentybn import ssv2, templates

    return Domain(
        pddl=load_pddl(), call_for=templates.call_for, name="twentybn",
        categories=dict(ssv2.DEFAULT_CATEGORIES),
    )  # fmt: skip
