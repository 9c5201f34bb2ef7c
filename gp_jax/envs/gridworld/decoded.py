"""Gridworld's test states decoded three ways, against the full ground truth.

For each model (`gp_jax.envs.gridworld.experiment.train_model`) the test images are
scored over the changeable propositions (what an action can change) with the static
layout fixed from ``:init``, as a robot knows its map:

* ``threshold``: each proposition above 0.5 on its own;
* ``enumeration``: the most likely of `sampler.consistent_states` (Gridworld alone has
  such a list);
* ``decoded``: `gp_jax.pddl.consistent.most_likely_states` under the domain's axioms, the
  layout and the box evidence (`BOX_EVIDENCE`): what any domain gets.

Each row has F1 and accuracy over the changeable propositions, the share of images whose
state breaks an axiom, and the share whose changeable propositions are all right.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gp_jax import decoding
from gp_jax.envs.gridworld import BOX_EVIDENCE, sampler
from gp_jax.pddl import Pddl
from gp_jax.pddl.combos import Layout

__all__ = ["enumeration_states", "evaluate", "report_section"]

EPS = 1e-3  # the closed loop's projection clamps alike (gp_jax.closed_loop.perceive)


def enumeration_states(states: np.ndarray, probs: np.ndarray, eps: float = EPS) -> np.ndarray:
    """``bool [B, N]``: the most likely of ``states [S, N]`` for each row of ``probs [B, N]``
    (independent Bernoulli, clamped to ``[eps, 1 - eps]``, NaN ignored)."""
    p = np.asarray(probs, np.float64)
    known = ~np.isnan(p)
    q = np.clip(np.where(known, p, 0.5), eps, 1.0 - eps)
    gain = np.where(known, np.log(q) - np.log1p(-q), 0.0)  # [B, N] log-odds
    best = np.argmax(gain @ np.asarray(states, np.float64).T, axis=1)
    return np.asarray(states, bool)[best]


def evaluate(
    pddl: Pddl,
    layout: Layout,
    outputs: Mapping[str, np.ndarray],
    changeable: np.ndarray,
) -> dict[str, Any]:
    """:func:`gp_jax.decoding.compare` of threshold, enumeration and decoded test states.

    Args:
      outputs: the network's outputs on every test row (the final evaluation's,
        :func:`gp_jax.train.evaluate_outputs`): ``logits``, ``valid``, ``state`` ``[E, 2, N]``,
        ``boxes [E, 2, O, 4]``, ``present [E, 2, O]``.
      changeable: ``bool [N]``, the propositions scored.
    """
    flat = {k: np.reshape(v, (-1, *np.shape(v)[2:])) for k, v in outputs.items()}
    probs = decoding.probabilities(flat["logits"], flat["valid"], layout.prop_predicate)
    changeable = np.asarray(changeable, bool)
    init = np.asarray(pddl.initial_state, bool)
    probs = np.where(changeable[None], probs, init[None].astype(np.float64))  # the map
    layout_evidence = np.stack([~changeable & init, ~changeable & ~init])  # [2, N]
    boxes = decoding.box_evidence_fn(pddl, layout, BOX_EVIDENCE)(flat["boxes"], flat["present"])
    evidence = boxes | layout_evidence[None]
    enumerated = enumeration_states(sampler.consistent_states(pddl), probs)
    return decoding.compare(
        pddl,
        layout,
        probs,
        truth=flat["state"],
        counted=changeable,
        evidence=evidence,
        others={"enumeration": enumerated},
    )


def report_section(models: Mapping[str, Mapping[str, Any]], titles: Mapping[str, str]) -> str:
    """report.md's "Consistent states" section: per model, the three decodings."""
    lines = [
        "",
        "## Consistent states (test images, changeable propositions)",
        "",
        "Each proposition thresholded at 0.5, the most likely of the enumerated consistent "
        "states, and the most likely state under the domain's axioms, the layout (from "
        "`:init`) and the box evidence (`gp_jax.pddl.consistent`). Scores count the "
        "changeable propositions of every test image against the full state; *break an "
        "axiom*: images whose state breaks at least one ground axiom clause; *exact state*: "
        "images whose changeable propositions are all right.",
    ]
    for mode, r in models.items():
        if not r.get("decoded"):
            continue
        lines += ["", f"### {titles.get(mode, mode)}", "", *decoding.decoded_table(r["decoded"])]
    return "\n".join(lines) + "\n"
