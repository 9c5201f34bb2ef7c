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

The probabilities are calibrated first (:func:`calibrate`): fitted per predicate on the
``val`` split by one of :data:`CALIBRATIONS`, against what :data:`CALIBRATION_FITS` names:
the full states of its changeable propositions (default: a held-out sample of full states,
which no training step sees), or its labelled entries, labelled as the model's training split
is (full states for the Oracle, the actions' partial labels for the others). The expected
calibration error is measured on the test images' changeable propositions against their
full states, raw and after each calibration.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gp_jax import calibration, decoding
from gp_jax.envs.gridworld import BOX_EVIDENCE, sampler
from gp_jax.pddl import Pddl
from gp_jax.pddl.combos import Layout

__all__ = ["CALIBRATIONS", "calibrate", "enumeration_states", "evaluate", "report_section"]

EPS = 1e-3  # the closed loop's projection clamps alike (gp_jax.closed_loop.perceive)
#: "none": raw probabilities; "temperature": one temperature per predicate; "platt": a
#: temperature and a bias per predicate (``gp_jax.calibration.fit_platt``).
CALIBRATIONS = ("none", "temperature", "platt")
#: What the calibration is fitted against on the val split: "state", the full states of the
#: changeable propositions; "labels", the entries the model's kind of labels decides.
CALIBRATION_FITS = ("state", "labels")


def _state_entries(
    outputs: Mapping[str, np.ndarray], changeable: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(z [M], t [M], n [M])``: logit, full-state truth and proposition of every scored
    changeable entry of ``outputs`` (``[E, 2, N]`` rows)."""
    logits = np.asarray(outputs["logits"], np.float64)
    keep = np.asarray(outputs["valid"], bool) & np.asarray(changeable, bool)
    props = np.broadcast_to(np.arange(logits.shape[-1]), logits.shape)
    return logits[keep], np.asarray(outputs["state"], bool)[keep], props[keep]


def calibrate(
    layout: Layout,
    val_out: Mapping[str, np.ndarray] | None,
    test_out: Mapping[str, np.ndarray],
    changeable: np.ndarray,
    method: str,
    fit: str = "state",
) -> tuple[dict[str, Any], np.ndarray | None, np.ndarray | None]:
    """Fits every calibration of :data:`CALIBRATIONS` per predicate on ``val_out`` and
    measures each one's ECE on ``test_out``'s changeable propositions.

    Args:
      val_out, test_out: a split's outputs (:func:`gp_jax.train.evaluate_outputs`): ``logits``,
        ``valid``, ``labels`` (val: those the model's training is labelled like), ``state``
        ``[E, 2, ...]``; ``val_out`` None: no calibration.
      method: the calibration kept (one of :data:`CALIBRATIONS`).
      fit: what it is fitted against (one of :data:`CALIBRATION_FITS`).

    Returns:
      ``(record, temperatures [P] | None, biases [P] | None)``: the JSON record (``method``,
      ``fitted_per``, ``val_entries``, ``ece`` {calibration: overall test ECE}, ``ece_before``
      and ``ece_after`` tables, the fitted values) and the kept calibration's parameters.
    """
    if method not in CALIBRATIONS:
        raise ValueError(f"calibration: expected one of {CALIBRATIONS}, got {method!r}")
    if fit not in CALIBRATION_FITS:
        raise ValueError(f"calibration_fit: expected one of {CALIBRATION_FITS}, got {fit!r}")
    pp, names = np.asarray(layout.prop_predicate), layout.predicates
    z, t, props = _state_entries(test_out, changeable)
    before = calibration.ece_table(z, t, props, pp, names)
    record: dict[str, Any] = {"method": method, "ece_before": before}
    if val_out is None:
        record.update(method="none", ece={"none": before["overall"]})
        record["note"] = "no validation split: the checkpoint stays uncalibrated"
        return record, None, None
    if fit == "state":
        vz, vt, vprops = _state_entries(val_out, changeable)
    else:
        vz, vt, vprops = calibration.labelled_entries(
            val_out["logits"], val_out["labels"], val_out["valid"]
        )
    groups = pp[vprops]
    fitted = {
        "temperature": (calibration.fit_temperatures(vz, vt, groups, layout.num_predicates), None),
        "platt": calibration.fit_platt(vz, vt, groups, layout.num_predicates),
    }
    after = {k: calibration.ece_table(z, t, props, pp, names, *v) for k, v in fitted.items()}
    record.update(
        fitted_per="predicate",
        fitted_on=fit,
        val_entries=int(len(vz)),
        ece={"none": before["overall"], **{k: v["overall"] for k, v in after.items()}},
    )
    if method == "none":
        return record, None, None
    temps, biases = fitted[method]
    record["temperatures"] = dict(zip(names, temps.tolist(), strict=True))
    if biases is not None:
        record["biases"] = dict(zip(names, biases.tolist(), strict=True))
    record["ece_after"] = after[method]
    return record, temps, biases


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
    temperatures: np.ndarray | None = None,
    biases: np.ndarray | None = None,
) -> dict[str, Any]:
    """:func:`gp_jax.decoding.compare` of threshold, enumeration and decoded test states.

    Args:
      outputs: the network's outputs on every test row (the final evaluation's,
        :func:`gp_jax.train.evaluate_outputs`): ``logits``, ``valid``, ``state`` ``[E, 2, N]``,
        ``boxes [E, 2, O, 4]``, ``present [E, 2, O]``.
      changeable: ``bool [N]``, the propositions scored.
      temperatures, biases: ``[P]`` calibration (:func:`calibrate`); None: raw.
    """
    flat = {k: np.reshape(v, (-1, *np.shape(v)[2:])) for k, v in outputs.items()}
    logits = flat["logits"]
    if temperatures is not None:
        logits = calibration.apply_temperatures(logits, temperatures, layout.prop_predicate, biases)
    probs = decoding.probabilities(logits, flat["valid"], layout.prop_predicate)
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
        method = (r.get("calibration") or {}).get("method", "none")
        lines += [
            "",
            f"### {titles.get(mode, mode)} ({_METHOD_TEXT[method]} probabilities)",
            "",
            *decoding.decoded_table(r["decoded"]),
        ]
    return "\n".join(lines) + "\n" + calibration_section(models, titles)


_METHOD_TEXT = {
    "none": "uncalibrated",
    "temperature": "temperature-scaled",
    "platt": "Platt-scaled",
}


def _ece(x: float | None) -> str:
    return "-" if x is None else f"{x:.4f}"


def calibration_section(models: Mapping[str, Mapping[str, Any]], titles: Mapping[str, str]) -> str:
    """report.md's "Calibration" section: per model, the test ECE raw and after each fit."""
    rows = {m: r["calibration"] for m, r in models.items() if r.get("calibration")}
    if not rows:
        return ""
    lines = [
        "",
        "## Calibration (test images, changeable propositions)",
        "",
        "Expected calibration error (15 bins) of the test images' changeable propositions "
        "against their full states: raw, after one temperature per predicate, and after a "
        "temperature and a bias per predicate (Platt scaling), each fitted on the validation "
        "split, against what *fitted on* says: `state`, the full states of its changeable "
        "propositions (held-out full states, which no training step sees); `labels`, its "
        "labelled entries, labelled as the model's training split is (full states for the "
        "Oracle, the actions' labels for the others). *Kept*: the calibration the checkpoint "
        "stores and the decoded states above use.",
        "",
        "| model | fitted on | val entries | ECE raw | ECE temperature | ECE temperature + bias "
        "| kept |",
        "| --- | --- | ---: | ---: | ---: | ---: | --- |",
    ]
    for mode, c in rows.items():
        ece = c["ece"]
        lines.append(
            f"| {titles.get(mode, mode)} | {c.get('fitted_on', '-')} | "
            f"{c.get('val_entries', '-')} | {_ece(ece.get('none'))} | "
            f"{_ece(ece.get('temperature'))} | {_ece(ece.get('platt'))} | {c['method']} |"
        )
    notes = sorted({c["note"] for c in rows.values() if "note" in c})
    lines += [*(["", *(f"Uncalibrated: {n}." for n in notes)] if notes else [])]
    return "\n".join(lines) + "\n"
