"""Test-time figures of a trained model beyond Table I: calibration and consistent states.

After training, :func:`score_outputs` takes the network's outputs on the validation and test
splits (those of the final evaluation, :func:`gp_jax.train.evaluate_outputs`) and

* fits one temperature per predicate on the validation split (:mod:`gp_jax.calibration`),
  stores them in the checkpoint's metadata (:func:`gp_jax.checkpoint.update_metadata`, so
  :class:`gp_jax.infer.Predictor` applies them) and measures the ECE on the test split
  before and after (``calibration.png``: the reliability diagram);
* scores the test predictions twice: thresholded at 0.5 (each proposition on its own, as
  Table I) and decoded (:func:`gp_jax.pddl.consistent.most_likely_states`: the most likely
  state under the domain's axioms and the box evidence), both against the labelled
  entries, with the share of images whose state breaks at least one axiom.

:func:`compare` is the scoring itself, shared with the Gridworld experiment, which also
counts exact states against its full ground truth. :func:`report_section` renders both as
Markdown for ``report.md``.

Conventions: a thresholded state reads a proposition the network did not score (an object
without a box) as false, as the planner does; the decoder chooses those freely.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax import calibration
from gp_jax import checkpoint as ckpt_lib
from gp_jax import metrics as metrics_lib
from gp_jax.pddl import Pddl
from gp_jax.pddl.combos import Layout

__all__ = [
    "CALIBRATION_PLOT",
    "compare",
    "decode",
    "records_extras",
    "report_section",
    "score_outputs",
    "threshold",
]

CALIBRATION_PLOT = "calibration.png"
DECODING_TITLES = {
    "threshold": "threshold at 0.5",
    "enumeration": "most likely enumerated state",
    "decoded": "most likely consistent state",
}


def probabilities(
    logits: np.ndarray,
    valid: np.ndarray,
    prop_predicate: np.ndarray,
    temperatures: np.ndarray | None = None,
) -> np.ndarray:
    """``float64 [..., N]`` probabilities (after ``temperatures [P]``), NaN where not valid."""
    z = np.asarray(logits, np.float64)
    if temperatures is not None:
        z = calibration.apply_temperatures(z, temperatures, prop_predicate)
    return np.where(np.asarray(valid, bool), calibration.sigmoid(z), np.nan)


def threshold(probs: np.ndarray) -> np.ndarray:
    """``bool [..., N]``: probability > 0.5 (NaN: false)."""
    return np.nan_to_num(np.asarray(probs, np.float64), nan=0.0) > 0.5


def decode(pddl: Pddl, probs: np.ndarray, evidence: np.ndarray | None = None) -> np.ndarray:
    """``bool [B, N]``: the most likely consistent state of each row of ``probs [B, N]``
    (``evidence bool [B, 2, N]``: literals fixed true | false)."""
    from gp_jax.pddl import consistent

    return np.asarray(consistent.most_likely_states(pddl, probs, evidence=evidence), bool)


def _counts(
    pred: np.ndarray, target: np.ndarray, counted: np.ndarray, prop_predicate: np.ndarray, p: int
) -> dict[str, np.ndarray]:
    """Confusion counts per predicate ``{tp, fp, fn, tn}: int64 [P]`` of ``[B, N]`` arrays."""
    groups = np.broadcast_to(np.asarray(prop_predicate), pred.shape)[counted]
    pred, target = pred[counted], target[counted]
    cells = {
        "tp": pred & target,
        "fp": pred & ~target,
        "fn": ~pred & target,
        "tn": ~pred & ~target,
    }
    return {k: np.bincount(groups, v, minlength=p).astype(np.int64) for k, v in cells.items()}


def compare(
    pddl: Pddl,
    layout: Layout,
    probs: np.ndarray,
    *,
    labels: np.ndarray | None = None,
    truth: np.ndarray | None = None,
    counted: np.ndarray | None = None,
    evidence: np.ndarray | None = None,
    others: Mapping[str, np.ndarray] | None = None,
) -> dict[str, dict[str, Any]]:
    """Thresholded against decoded states of ``probs float [B, N]`` (NaN: not scored).

    Args:
      labels: ``bool [B, 2, N]`` (pos | neg) partial labels: the scores count the labelled
        scored entries.
      truth: ``bool [B, N]`` full states (instead of ``labels``): every scored entry counts,
        and ``exact_state`` is the share of rows whose ``counted`` propositions all match.
      counted: ``bool [N]``, the propositions scored (default all), e.g. Gridworld's
        changeable ones.
      evidence: ``bool [B, 2, N]`` literals fixed for the decoder.
      others: more ``name -> bool [B, N]`` states scored alike (e.g. Gridworld's enumeration).

    Returns:
      ``{"threshold" | "decoded" | other: {"overall_f1", "average_f1", "overall_accuracy",
      "metrics", "breaks_axioms" (share of rows), "num_breaking", "exact_state" (None
      without truth), "num_states"}}``.
    """
    from gp_jax.pddl import consistent

    probs = np.asarray(probs, np.float64)
    b, n = probs.shape
    counted = np.ones(n, bool) if counted is None else np.asarray(counted, bool)
    scored = ~np.isnan(probs) & counted[None]
    if truth is not None:
        target = np.asarray(truth, bool)
        entries = scored
    elif labels is not None:
        labels = np.asarray(labels, bool)
        target = labels[:, 0]
        entries = scored & (labels[:, 0] | labels[:, 1])
    else:
        raise ValueError("compare: give labels or truth")
    states = {"threshold": threshold(probs), **dict(others or {})}
    states["decoded"] = decode(pddl, probs, evidence)
    out = {}
    for name, state in states.items():
        counts = _counts(state, target, entries, layout.prop_predicate, layout.num_predicates)
        keep = sorted({int(layout.prop_predicate[i]) for i in np.flatnonzero(counted)})
        table = metrics_lib.summarize(
            {k: v[keep] for k, v in counts.items()}, [layout.predicates[p] for p in keep]
        )
        breaking = np.asarray(consistent.breaks_axioms(pddl, state), bool)
        exact = None
        if truth is not None:
            exact = float(np.all((state == target) | ~counted[None], axis=1).mean())
        out[name] = {
            "overall_f1": table["Overall"]["f1"],
            "average_f1": table["Average"]["f1"],
            "overall_accuracy": table["Overall"]["accuracy"],
            "metrics": table,
            "breaks_axioms": float(breaking.mean()),
            "num_breaking": int(breaking.sum()),
            "exact_state": exact,
            "num_states": int(b),
        }
    return out


def score_outputs(
    pddl: Pddl | None,
    layout: Layout,
    val_out: Mapping[str, np.ndarray] | None,
    test_out: Mapping[str, np.ndarray],
    ckpt_dir: str | os.PathLike[str] | None,
    plot_path: str | os.PathLike[str] | None,
    title: str,
    evidence_fn: Any = None,
) -> dict[str, Any]:
    """Calibration (fit on ``val_out``, stored in the latest checkpoint of ``ckpt_dir``, ECE
    on ``test_out``) and thresholded vs decoded test states (:func:`compare` on the labels).

    Args:
      pddl: the domain (None: no decoded states, the report says so).
      val_out, test_out: the network's outputs on every row of the splits (as
        :func:`gp_jax.train.evaluate_outputs` keeps them: ``logits``, ``valid``, ``labels`` ``[E, 2, ...]``,
        ``boxes``, ``present``); ``val_out`` None: no calibration, the report says so.
      evidence_fn: ``(boxes [B, O, 4], present [B, O]) -> bool [B, 2, N] | None``, the box
        evidence of each image (None: no evidence).

    Returns:
      ``{"calibration": {...}, "decoded": compare(...)}`` (JSON-ready).
    """
    z, t, props = calibration.labelled_entries(
        test_out["logits"], test_out["labels"], test_out["valid"]
    )
    before = calibration.ece_table(z, t, props, layout.prop_predicate, layout.predicates)
    temps = None
    cal: dict[str, Any] = {"ece_before": before}
    if val_out is None:
        cal["note"] = "no validation split: the checkpoint stays uncalibrated"
    else:
        vz, vt, vprops = calibration.labelled_entries(
            val_out["logits"], val_out["labels"], val_out["valid"]
        )
        groups = np.asarray(layout.prop_predicate)[vprops]
        temps = calibration.fit_temperatures(vz, vt, groups, layout.num_predicates)
        cal["temperatures"] = dict(zip(layout.predicates, temps.tolist(), strict=True))
        cal["val_entries"] = int(len(vz))
        cal["ece_after"] = calibration.ece_table(
            z, t, props, layout.prop_predicate, layout.predicates, temps
        )
        if ckpt_dir is not None:
            ckpt_lib.update_metadata(ckpt_dir, {calibration.METADATA_KEY: cal["temperatures"]})
    if plot_path is not None:
        curves = {"uncalibrated": (calibration.sigmoid(z), t)}
        if temps is not None:
            curves["calibrated"] = (
                calibration.sigmoid(z / temps[np.asarray(layout.prop_predicate)[props]]),
                t,
            )
        calibration.plot_reliability(curves, Path(plot_path), title)
    if pddl is None:
        return {"calibration": cal, "decoded": None}
    # [E, 2, ...] -> [2E, ...]: pre and post images are scored alike
    probs = probabilities(test_out["logits"], test_out["valid"], layout.prop_predicate, temps)
    flat = {k: np.reshape(v, (-1, *np.shape(v)[2:])) for k, v in test_out.items()}
    evidence = None
    if evidence_fn is not None:
        evidence = evidence_fn(flat["boxes"], flat["present"])
    decoded = compare(
        pddl,
        layout,
        probs.reshape((-1, probs.shape[-1])),
        labels=flat["labels"],
        evidence=evidence,
    )
    decoded["calibrated"] = temps is not None
    return {"calibration": cal, "decoded": decoded}


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def decoded_table(decoded: Mapping[str, Any]) -> list[str]:
    """Markdown rows: threshold vs decoded (F1, accuracy, axiom-breaking share, exact)."""
    names = [k for k in DECODING_TITLES if k in decoded]
    exact = any(decoded[k].get("exact_state") is not None for k in names)
    head = "| decoding | Overall F1 | Average F1 | accuracy | break an axiom |"
    rule = "| --- | ---: | ---: | ---: | ---: |"
    if exact:
        head, rule = head + " exact state |", rule + " ---: |"
    lines = [head, rule]
    for k in names:
        r = decoded[k]
        row = (
            f"| {DECODING_TITLES[k]} | {_num(r['overall_f1'])} | {_num(r['average_f1'])} | "
            f"{_num(r['overall_accuracy'])} | {_pct(r['breaks_axioms'])} "
            f"({r['num_breaking']} of {r['num_states']}) |"
        )
        if exact:
            row += f" {_pct(r.get('exact_state'))} |"
        lines.append(row)
    return lines


def report_section(extra: Mapping[str, Any]) -> str:
    """The report's "Consistent states" and "Calibration" sections of :func:`score_outputs`."""
    lines = ["", "## Consistent states", ""]
    decoded = extra["decoded"]
    if decoded is None:
        lines.append(f"Not decoded: {extra.get('note', 'no domain')}.")
    elif "note" in decoded:
        lines.append(f"Not measured: {decoded['note']}.")
    else:
        lines.append(
            "Test images scored on their labelled entries, each proposition thresholded on its "
            "own, and decoded as the most likely state that obeys the domain's axioms and the "
            f"box evidence ({'calibrated' if decoded.get('calibrated') else 'uncalibrated'} "
            "probabilities). 'break an axiom': the share of images whose state breaks at least "
            "one ground axiom clause."
        )
        lines += ["", *decoded_table(decoded)]
    lines.append("")
    cal = extra["calibration"]
    lines += ["## Calibration", ""]
    if "note" in cal:
        lines += [f"Uncalibrated: {cal['note']}.", ""]
    if "ece_before" not in cal:
        return "\n".join(lines) + "\n"
    lines.append(
        "Expected calibration error (15 bins) on the test split's labelled entries"
        + (", before and after one temperature per predicate fitted on the validation split "
           f"({cal['val_entries']} entries); the reliability diagram is `{CALIBRATION_PLOT}`."
           if "ece_after" in cal else ".")
    )  # fmt: skip
    after = cal.get("ece_after")
    temps = cal.get("temperatures", {})
    lines += ["", "| predicate | entries | ECE before | ECE after | temperature |"]
    lines.append("| --- | ---: | ---: | ---: | ---: |")
    before = cal["ece_before"]
    for name, value in before["per_predicate"].items():
        a = None if after is None else after["per_predicate"][name]
        temp = temps.get(name)
        lines.append(
            f"| `{name}` | {before['count'][name]} | {_num(value)} | {_num(a)} | "
            f"{'-' if temp is None else f'{temp:.3f}'} |"
        )
    lines.append(
        f"| **Overall** | {sum(before['count'].values())} | {_num(before['overall'])} | "
        f"{_num(None if after is None else after['overall'])} | |"
    )
    return "\n".join(lines) + "\n"


def box_evidence_fn(pddl: Pddl, layout: Layout, spec: Any) -> Any:
    """``(boxes [B, O, 4], present [B, O]) -> bool [B, 2, N]``, the box evidence of a
    :class:`gp_jax.pddl.evidence.BoxEvidence` spec for each image."""
    from gp_jax.pddl import evidence as evidence_lib

    def fn(boxes: np.ndarray, present: np.ndarray) -> np.ndarray:
        return np.stack(
            [
                evidence_lib.box_evidence(pddl, spec, layout.objects, b, p)
                for b, p in zip(
                    np.asarray(boxes, np.float64), np.asarray(present, bool), strict=True
                )
            ]
        )

    return fn


def records_extras(
    outputs: Mapping[str, Mapping[str, np.ndarray]] | None,
    layout: Layout,
    meta: Mapping[str, Any],
    workdir: Path,
    heading: str,
    pddl: Pddl | None = None,
    box_evidence: Any = None,
) -> dict[str, Any]:
    """:func:`score_outputs` of a records run: calibration on its val split, decoded test
    states with the domain its records (``meta``, the records' metadata) or its environment
    (``pddl``) carry and its :class:`gp_jax.pddl.evidence.BoxEvidence`, ``calibration.png``
    in ``workdir``.

    ``outputs``: ``{"test": rows, "val"?: rows}``, the final evaluation's outputs
    (:func:`gp_jax.train.evaluate_outputs`); None in a multi-process run, where nothing is
    measured (``--mode=report`` in one process measures it).
    """
    from gp_jax.pddl import stored

    if outputs is None:
        note = "a multi-process run; run --mode=report in one process to measure it"
        return {"calibration": {"note": note}, "decoded": {"note": note}}
    note = None
    if pddl is None:
        try:
            pddl = stored.pddl_from_metadata(meta, layout.propositions, "records metadata")
        except ValueError:
            note = "the records carry no domain text (built before they did): rebuild them"
    out = score_outputs(
        pddl,
        layout,
        outputs.get("val"),
        outputs["test"],
        workdir / "checkpoints",
        workdir / CALIBRATION_PLOT,
        f"{heading}: reliability on the test split",
        None
        if (pddl is None or box_evidence is None)
        else box_evidence_fn(pddl, layout, box_evidence),
    )
    if note is not None:
        out["note"] = note
    return out
