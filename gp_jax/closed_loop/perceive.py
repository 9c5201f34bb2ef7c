"""Perceivers: the symbolic state an agent believes, from the true state of a simulator.

A perceiver maps the simulator's true state ``bool [N]`` (in `Pddl.propositions`
order) to predicted probabilities ``float [N]``:

* :class:`TruePerceiver` is perfect (probabilities 0 and 1): the upper bound.
* :class:`PredictorPerceiver` renders the true state (image + one box per object)
  and runs a trained :class:`gp_jax.infer.Predictor` on the image.

The planner (`gp_jax.pddl.planner.plan_from_prediction`) thresholds the
probabilities; NaN means "not predicted" and counts as false there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gp_jax.pddl import Pddl

# renderer(true_propositions, objects) -> (image uint8 [H, W, 3], boxes float32 [O, 4]),
# boxes x1 y1 x2 y2 in pixels, one per name of `objects`, in that order.
Renderer = Callable[[Sequence[str], Sequence[str]], tuple[np.ndarray, np.ndarray]]


@runtime_checkable
class Perceiver(Protocol):
    """``perceive(true_state bool [N]) -> probabilities float [N]``; ``name`` labels reports."""

    name: str

    def perceive(self, state: np.ndarray) -> np.ndarray: ...


def true_propositions(pddl: Pddl, state: np.ndarray) -> list[str]:
    """Names of the propositions that hold in a complete state bool [N]."""
    return [pddl.propositions[i] for i in np.flatnonzero(state)]


class TruePerceiver:
    """The perfect perceiver: probability 1 for true propositions, 0 for false ones."""

    name = "perfect"

    def __init__(self, pddl: Pddl) -> None:
        self.pddl = pddl

    def perceive(self, state: np.ndarray) -> np.ndarray:
        s = np.asarray(state, dtype=bool)
        if s.shape != (self.pddl.num_propositions,):
            raise ValueError(
                f"TruePerceiver: expected a state of shape ({self.pddl.num_propositions},), "
                f"got {s.shape}"
            )
        return s.astype(np.float64)


class PredictorPerceiver:
    """Renders the true state and predicts its propositions with a trained classifier.

    Args:
      predictor: a :class:`gp_jax.infer.Predictor` (anything with ``layout`` and
        ``predict_batch(images [B, H, W, 3] uint8, boxes [B, O, 4], layout=...) -> [B, N']``);
        it preprocesses the rendering as its training pipeline did.
      pddl: the simulator's domain; its propositions fix the output order.
      renderer: draws a state (see `Renderer`), e.g. the Gridworld renderer.
      fill_static: static propositions (the map: which door joins which rooms, which
        key matches which lock) are taken from the problem's ``:init`` instead of the
        image, as a robot knows its map. False uses the prediction.
      static: bool [N], which propositions count as static; default `Pddl.static`
        (conservative: it leaves out propositions that share an axiom with a changing
        one, such as Gridworld's ``in(door, room_a)``; `GridworldWorld.fixed` is exact).
      reduced: run the network only on the argument combinations of the propositions
        read from the image (with ``fill_static`` and `GridworldWorld.fixed`, Gridworld
        needs 19 of its 585 combinations: the arity-3 ``connects`` is static), through
        ``predict_batch(..., layout=layout.select(...))``. Exact: each combination's
        logits depend on its own boxes only.

    Propositions the predictor cannot predict (not in its layout, or NaN because an
    object has no box) are NaN in the output (the planner reads NaN as false), unless
    ``fill_static`` fills them.

    Attributes:
      last_image, last_boxes: the most recent rendering (for figures).
    """

    name = "predictor"

    def __init__(
        self,
        predictor: Any,
        pddl: Pddl,
        renderer: Renderer,
        fill_static: bool = True,
        reduced: bool = True,
        static: np.ndarray | None = None,
    ) -> None:
        self.predictor = predictor
        self.pddl = pddl
        self.renderer = renderer
        self._fill_static = bool(fill_static)
        layout = predictor.layout
        self.objects: tuple[str, ...] = tuple(layout.objects)
        missing = [o for o in self.objects if o not in pddl.objects]
        if missing:
            raise ValueError(
                f"PredictorPerceiver: the predictor's objects {missing} are not objects of "
                f"the domain '{pddl.domain_name}' ({list(pddl.objects)}): wrong checkpoint?"
            )
        where = {p: i for i, p in enumerate(layout.propositions)}
        # [N] index into the predictor's propositions, -1 = not predicted.
        source = np.array([where.get(p, -1) for p in pddl.propositions], dtype=np.int64)
        if not (source >= 0).any():
            raise ValueError(
                "PredictorPerceiver: the predictor predicts none of the domain's propositions"
            )
        self.unpredicted = tuple(p for p, i in zip(pddl.propositions, source, strict=True) if i < 0)
        self._static = np.asarray(pddl.static if static is None else static, dtype=bool)
        if self._static.shape != (pddl.num_propositions,):
            raise ValueError(
                f"PredictorPerceiver: static must be bool [{pddl.num_propositions}], "
                f"got shape {self._static.shape}"
            )
        self._init = np.asarray(pddl.initial_state, dtype=np.float64)
        # The domain propositions read from the image and where they come from.
        read = (source >= 0) & ~(self._static if self._fill_static else False)
        self._targets = np.flatnonzero(read)  # [R] domain indices
        self._sources = source[self._targets]  # [R] predictor indices
        self._layout = layout.select(self._sources) if reduced else None
        self.last_image: np.ndarray | None = None
        self.last_boxes: np.ndarray | None = None

    def perceive(self, state: np.ndarray) -> np.ndarray:
        s = np.asarray(state, dtype=bool)
        image, boxes = self.renderer(true_propositions(self.pddl, s), self.objects)
        self.last_image, self.last_boxes = image, boxes
        boxes = np.asarray(boxes, np.float32)[None]
        if self._layout is not None:
            probs = self.predictor.predict_batch(image[None], boxes, layout=self._layout)[0]
        else:
            probs = self.predictor.predict_batch(image[None], boxes)[0][self._sources]  # [R]
        probs = np.asarray(probs, dtype=np.float64)
        out = np.full(self.pddl.num_propositions, np.nan)
        out[self._targets] = probs
        if self._fill_static:
            out = np.where(self._static, self._init, out)
        return out

    @property
    def fill_static(self) -> bool:
        """Whether static propositions come from ``:init`` (fixed at construction)."""
        return self._fill_static


class ProjectedPerceiver:
    """Snaps another perceiver's prediction to the most likely state that obeys the domain.

    The state maximising the likelihood of the predicted probabilities (independent
    Bernoulli per proposition; NaN propositions ignored) subject to every ground axiom
    clause of the domain and to the ``fixed`` propositions (the map, taken from ``:init``)
    is found by `gp_jax.pddl.consistent.most_likely_state` (exact weighted MaxSAT: no list
    of consistent states is needed, so any domain can be projected) and returned as
    probabilities 0 / 1. A prediction that breaks an axiom (two things in hand, an open
    locked door) thus still yields a state the planner can trust. The output is 0 / 1, so
    `plan_from_prediction` reports no uncertain literals for it.

    Args:
      inner: the perceiver whose prediction is projected.
      pddl: the domain.
      fixed: bool [N], propositions held at their ``:init`` value (e.g.
        `GridworldWorld.fixed`); default none.
    """

    def __init__(self, inner: Perceiver, pddl: Pddl, fixed: np.ndarray | None = None) -> None:
        self.inner = inner
        self.name = f"{inner.name}+projection"
        self.pddl = pddl
        n = pddl.num_propositions
        fixed = np.zeros(n, bool) if fixed is None else np.asarray(fixed, dtype=bool)
        if fixed.shape != (n,):
            raise ValueError(f"ProjectedPerceiver: fixed must be bool [{n}], got {fixed.shape}")
        init = np.asarray(pddl.initial_state, dtype=bool)
        self.evidence = np.stack([fixed & init, fixed & ~init])  # [2, N] true | false

    def perceive(self, state: np.ndarray) -> np.ndarray:
        from gp_jax.pddl import consistent

        p = np.asarray(self.inner.perceive(state), dtype=np.float64)
        best = consistent.most_likely_state(self.pddl, p, evidence=self.evidence)
        return best.astype(np.float64)
