"""Which box evidence picks each video's keyframes, from the boxes alone (no decoding).

Each video is audited where it is processed (`audit_video`, in the worker of a local or a
Beam build, so that both see the same boxes); its chunk's summary counts the entries per
action (`add`) and the report sums the chunks (`merge`, `summarize`): per action, how many
videos it has, how many the build's keyframe rule can pick frames for, the share of those
whose picked frames also satisfy the `contact` rule's evidence (1.0 by construction under
`contact`; the measure of the first rule's picks under `overlap`), and, for the videos with
no usable keyframes, why: the first piece of evidence no frame shows (`explain`). The build
report stores it under `keyframes`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from gp_jax.data import contact as ct
from gp_jax.data import keyframes as kf


def _name(objects: Sequence[str], pair: Sequence[int]) -> tuple[str, str]:
    return objects[int(pair[0])], objects[int(pair[1])]


def evidence_of(lits: kf.BoxLiterals, objects: Sequence[str]) -> list[str]:
    """The evidence a phase's literals ask of its frames, in words (for the audit tables)."""
    out = [f"visible({objects[i]})" for i in lits.visible]
    out += [f"not visible({objects[i]})" for i in lits.invisible]
    hand_pairs = {tuple(p) for k in ("contact", "held") for p in getattr(lits, k).tolist()}
    for p in lits.touching.tolist():
        if tuple(p) not in hand_pairs and tuple(p[::-1]) not in hand_pairs:
            out.append("overlap({}, {})".format(*_name(objects, p)))
    out += ["contact({}, {})".format(*_name(objects, p)) for p in lits.contact]
    out += ["moves-with({}, {})".format(*_name(objects, p[::-1])) for p in lits.held]
    out += ["free({}, {}) preferred".format(*_name(objects, p)) for p in lits.free]
    return out


def explain(
    lits: tuple[kf.BoxLiterals, kf.BoxLiterals],
    boxes: np.ndarray,
    present: np.ndarray,
    objects: Sequence[str],
) -> str:
    """Why a video has no usable keyframes: the first phase and evidence no frame shows
    (boxes [F, O, 4], present [F, O]), or that each phase has frames but no boundary
    leaves one on each side."""
    for phase, lt in zip(("pre", "post"), lits, strict=True):
        plain = dataclasses.replace(lt, contact=lt.contact[:0], held=lt.held[:0], free=lt.free[:0])
        if not kf.consistent_frames(plain, boxes, present).any():
            return f"{phase}: no frame shows the visibility and overlap literals"
        ok = kf.consistent_frames(plain, boxes, present)
        for kind, fn, what in (
            ("contact", ct.contact, "contact(hand, {x}) beyond bare overlap"),
            ("held", ct.gripped, "{x}'s box moving with the hand's"),
        ):
            for h, x in getattr(lt, kind):
                m = fn(boxes[:, h], boxes[:, x], present[:, h], present[:, x], lt.evidence)
                if not (ok & m).any():
                    return f"{phase}: no frame shows " + what.format(x=objects[x])
                ok &= m
    return "pre frames all come after the post frames"


class Audit(NamedTuple):
    """One video's audit: its action (the call's name), whether the build's rule picked
    frames, whether those show the `contact` rule's evidence, and why nothing was picked
    ("" when picked)."""

    action: str
    picked: bool
    satisfied: bool
    why: str = ""


def audit_video(
    call: str,
    lits: tuple[kf.BoxLiterals, kf.BoxLiterals],
    contact_lits: tuple[kf.BoxLiterals, kf.BoxLiterals],
    boxes: np.ndarray,
    present: np.ndarray,
    objects: Sequence[str],
    sel: tuple[np.ndarray, np.ndarray] | None,
) -> Audit:
    """Audits one video of `call` by its picked frames `sel` (positions into its F annotated
    frames, from `kf.select` under the build's rule, `lits`) against the `contact` rule's
    literals `contact_lits`. boxes [F, O, 4], present [F, O]."""
    action = call.split("(")[0]
    if sel is None:
        return Audit(action, False, False, explain(lits, boxes, present, objects))
    ok = all(
        kf.consistent_frames(lt, boxes, present)[pos].all()
        for lt, pos in zip(contact_lits, sel, strict=True)
    )
    return Audit(action, True, ok)


def _row(per_action: dict[str, dict[str, Any]], name: str) -> dict[str, Any]:
    return per_action.setdefault(name, {"videos": 0, "picked": 0, "satisfied": 0, "skipped": {}})


def add(per_action: dict[str, dict[str, Any]], audit: Audit) -> None:
    """Counts one video's audit under its action."""
    row = _row(per_action, audit.action)
    row["videos"] += 1
    row["picked"] += int(audit.picked)
    row["satisfied"] += int(audit.satisfied)
    if not audit.picked:
        row["skipped"][audit.why] = row["skipped"].get(audit.why, 0) + 1


def merge(into: dict[str, dict[str, Any]], other: Mapping[str, Mapping[str, Any]]) -> None:
    """Adds the per-action counts `other` (of another chunk) to `into`."""
    for name, r in other.items():
        row = _row(into, name)
        for k in ("videos", "picked", "satisfied"):
            row[k] += r[k]
        for why, n in r["skipped"].items():
            row["skipped"][why] = row["skipped"].get(why, 0) + n


def summarize(per_action: Mapping[str, Mapping[str, Any]], rule: kf.Rule) -> dict[str, Any]:
    """The report's section from the per-action counts of every chunk (`add`, `merge`): per
    action and in total, videos, picked, satisfied (picked frames with the evidence of the
    `contact` rule), the satisfied share and why the rest were skipped."""
    per = {name: {**r, "skipped": dict(r["skipped"])} for name, r in per_action.items()}
    total = {k: sum(r[k] for r in per.values()) for k in ("videos", "picked", "satisfied")}
    for r in per.values():
        r["satisfied_share"] = round(r["satisfied"] / r["picked"], 4) if r["picked"] else None
    return {"rule": rule.to_json(), "total": total, "per_action": dict(sorted(per.items()))}


def format_summary(summary: Mapping[str, Any]) -> str:
    """A short table for the terminal: per action videos, picked, share with contact."""
    lines = [f"keyframe rule {summary['rule']['name']}: " + ", ".join(
        f"{k} {v}" for k, v in summary["total"].items()
    )]  # fmt: skip
    for name, r in summary["per_action"].items():
        share = "-" if r["satisfied_share"] is None else f"{r['satisfied_share']:.2f}"
        lines.append(f"  {name:<32} {r['videos']:>5} {r['picked']:>5} {share:>6}")
        lines += [f"      skipped {n}: {why}" for why, n in sorted(r["skipped"].items())]
    return "\n".join(lines)
