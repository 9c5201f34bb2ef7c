"""Box evidence: the literals an image's object boxes decide for sure (docs/design.md §8).

A domain names, in a `BoxEvidence`, which of its predicates boxes decide:

* ``visible``: a unary predicate that holds of an object iff it has a box;
* ``contact``: binary predicates (contact-like relations: touching, in, on) that are
  false between two objects whose boxes are disjoint by more than ``margin`` pixels.

Overlapping or near boxes decide nothing: things in contact overlap, but overlap is no
contact. An object without a box says nothing about its relations (it may be hidden in a
hand). The result is `evidence` for `gp_jax.pddl.consistent.most_likely_state`.
NumPy only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gp_jax.pddl.domain import Pddl


@dataclasses.dataclass(frozen=True)
class BoxEvidence:
    """Which predicates of a domain the boxes decide (stored in checkpoint metadata as JSON).

    Attributes:
      visible: the unary predicate that holds iff the object has a box (None: none).
      contact: binary predicates that are false between objects whose boxes are disjoint
        by more than `margin`.
      margin: pixels; two boxes are disjoint by more than `margin` when the gap between
        them along x or along y exceeds it.
    """

    visible: str | None = None
    contact: tuple[str, ...] = ()
    margin: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "contact", tuple(self.contact))
        if not (np.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"BoxEvidence.margin must be a finite number >= 0, got {self.margin}")

    def to_dict(self) -> dict[str, Any]:
        return {"visible": self.visible, "contact": list(self.contact), "margin": self.margin}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> BoxEvidence:
        unknown = set(d) - {"visible", "contact", "margin"}
        if unknown:
            raise ValueError(
                f"box evidence: unknown keys {sorted(unknown)}; expected visible, contact, margin"
            )
        return cls(
            visible=d.get("visible"),
            contact=tuple(d.get("contact", ())),
            margin=float(d.get("margin", 0.0)),
        )

    def check(self, pddl: Pddl) -> None:
        """Raise ValueError unless the predicates exist in `pddl` with the right arity."""
        wanted = ([(self.visible, 1)] if self.visible is not None else []) + [
            (p, 2) for p in self.contact
        ]
        for name, arity in wanted:
            if name not in pddl.predicates:
                raise ValueError(
                    f"box evidence names predicate '{name}', which domain "
                    f"'{pddl.domain_name}' does not declare: expected one of "
                    f"{', '.join(pddl.predicates)}"
                )
            if pddl.arity(name) != arity:
                raise ValueError(
                    f"box evidence: predicate '{name}' of domain '{pddl.domain_name}' takes "
                    f"{pddl.arity(name)} arguments; {'visible' if arity == 1 else 'contact'} "
                    f"predicates take {arity}"
                )


def gaps(boxes: np.ndarray) -> np.ndarray:
    """Separation between every two boxes: float [O, 4] -> [O, O], max of the x and y gaps.

    Negative or zero where the boxes overlap or touch.
    """
    b = np.asarray(boxes, dtype=np.float64)
    gx = np.maximum(b[None, :, 0] - b[:, None, 2], b[:, None, 0] - b[None, :, 2])
    gy = np.maximum(b[None, :, 1] - b[:, None, 3], b[:, None, 1] - b[None, :, 3])
    return np.maximum(gx, gy)


def box_evidence(
    pddl: Pddl,
    spec: BoxEvidence,
    objects: Sequence[str],
    boxes: np.ndarray,
    present: np.ndarray,
) -> np.ndarray:
    """The literals the boxes decide: bool [2 (pos | neg), N].

    Args:
      pddl: the domain and problem.
      spec: which predicates the boxes decide.
      objects: [O] names of the objects the boxes are of (objects of `pddl` not named
        here get no evidence).
      boxes: float [O, 4], x1 y1 x2 y2 in pixels (rows of absent objects are ignored).
      present: bool [O], whether each object has a box in the image.
    """
    spec.check(pddl)
    objects = list(objects)
    boxes = np.asarray(boxes, dtype=np.float64)
    present = np.asarray(present, dtype=bool)
    if boxes.shape != (len(objects), 4) or present.shape != (len(objects),):
        raise ValueError(
            f"box evidence: expected boxes [{len(objects)}, 4] and present [{len(objects)}] "
            f"for {len(objects)} objects, got {boxes.shape} and {present.shape}"
        )
    unknown = [o for o in objects if o not in pddl.objects]
    if unknown:
        raise ValueError(
            f"box evidence: {', '.join(unknown)} not objects of problem '{pddl.problem_name}' "
            f"(expected some of {', '.join(pddl.objects)})"
        )
    if present.any() and not np.isfinite(boxes[present]).all():
        raise ValueError("box evidence: the boxes of present objects must be finite")
    where = {o: i for i, o in enumerate(objects)}
    far = gaps(np.where(present[:, None], boxes, 0.0)) > spec.margin
    out = np.zeros((2, pddl.num_propositions), dtype=bool)
    contact = set(spec.contact)
    for n in range(pddl.num_propositions):
        pred, args = pddl.proposition_parts(n)
        if pred == spec.visible:
            i = where.get(args[0])
            if i is not None:
                out[0 if present[i] else 1, n] = True
        elif pred in contact:
            i, j = where.get(args[0]), where.get(args[1])
            if i is not None and j is not None and present[i] and present[j] and far[i, j]:
                out[1, n] = True
    return out
