"""Which box evidence picks each video's keyframes, from the boxes alone (no decoding).

`summarise` goes over a build's planned videos and reports, per action: how many videos it
has, how many the build's keyframe rule can pick frames for, the share of those whose picked
frames also satisfy the `contact` rule's evidence (1.0 by construction under `contact`; the
measure of the first rule's picks under `overlap`), and, for the videos with no usable
keyframes, why: the first piece of evidence no frame shows (`explain`). The build report
stores it under `keyframes`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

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


def summarise(
    chunks: Mapping[str, Sequence[Sequence[Any]]],
    rule: kf.Rule,
    propositions: Sequence[str],
    contact: kf.Rule = kf.CONTACT,
) -> dict[str, Any]:
    """Per action (task.call's action name) and in total: videos, picked, satisfied (picked
    frames with the evidence of the `contact` rule), skipped reasons. `chunks`: split ->
    chunks -> tasks with `call`, `objects`, `labels` [2, 2, N], `lits` (under `rule`),
    `boxes` (a `VideoBoxes`), `k` and `span`; tasks without boxes or literals (a distributed
    build's) are left out."""
    per: dict[str, dict[str, Any]] = {}
    strict: dict[str, tuple[kf.BoxLiterals, ...]] = {}
    for t in (t for cs in chunks.values() for c in cs for t in c):
        if t.boxes is None or t.lits is None:
            continue
        vb = t.boxes
        row = per.setdefault(
            t.call.split("(")[0], {"videos": 0, "picked": 0, "satisfied": 0, "skipped": {}}
        )
        row["videos"] += 1
        sel = kf.select(t.lits, vb.boxes, vb.present, vb.frames, t.k, t.span)
        if sel is None:
            why = explain(t.lits, vb.boxes, vb.present, t.objects)
            row["skipped"][why] = row["skipped"].get(why, 0) + 1
            continue
        row["picked"] += 1
        if t.call not in strict:
            strict[t.call] = tuple(
                kf.box_literals(propositions, t.labels[j], t.objects, rule=contact) for j in (0, 1)
            )
        lits = strict[t.call]
        ok = all(
            kf.consistent_frames(lt, vb.boxes, vb.present)[pos].all()
            for lt, pos in zip(lits, sel, strict=True)
        )
        row["satisfied"] += int(ok)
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
