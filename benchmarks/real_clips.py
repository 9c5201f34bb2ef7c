"""Keyframe rules on the 13 Something-Else example clips, checked against annotated contact.

    python -m benchmarks.real_clips --clips DIR [--k 4] [--out SCRATCH]

DIR holds the clips where a user has them: `annotated_videos/<clip>/*.jpg` and
`annotations.json` of the public repository `joaanna/something_else` (never in this
repository). The script writes a manifest with one frame folder per clip and the
Something-Else boxes, builds it through `gp_jax.data.build.build` with the 20BN
domain once per keyframe rule (`overlap`, the first rule, and `contact`), reads the records'
source frame indices back and prints, per clip, the picked pre and post frames. Then, for each
hand literal the labels state (`touching(hand, x)`, `in(x, hand)`, positive and negative), the
share of picked frames at which it holds by the contact and holding frames annotated by eye in
`benchmarks/real_clips.json`. Timing is not the point here; the shares are.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax.data import build as bd
from gp_jax.data import keyframes as kf
from gp_jax.data import manifest, records
from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import templates

ANNOTATIONS = Path(__file__).with_name("real_clips.json")
RULES = {"overlap": kf.OVERLAP, "contact": kf.Rule()}
KINDS = ("touching", "not touching", "in", "not in")


def _in(ranges: Sequence[Sequence[int]], t: int) -> bool:
    return any(a <= t <= b for a, b in ranges)


def write_manifest(clips_dir: Path, clips: Sequence[Mapping[str, Any]], out: Path) -> Path:
    """One manifest line per annotated clip: its frame folder and boxes (frame position ->
    track -> box), the call of its template, and its slot objects' tracks."""
    se = json.loads((clips_dir / "annotations.json").read_text())
    path = out / "manifest.jsonl"
    with open(path, "w") as f:
        for c in clips:
            folder = clips_dir / "annotated_videos" / c["clip"]
            names = sorted(p.name for p in folder.glob("*.jpg"))
            boxes: dict[int, dict[str, list[float]]] = {}
            for frame in se[c["clip"]]:
                t = names.index(frame["name"].split("/")[-1])
                boxes[t] = {
                    lab["standard_category"]: [lab["box2d"][k] for k in ("x1", "y1", "x2", "y2")]
                    for lab in frame["labels"]
                }
            tracks = dict(c["objects"])
            if any("hand" in b for b in boxes.values()):
                tracks["hand"] = "hand"
            call = templates.call_of(templates.template_id(c["template"]))
            manifest.write_line(f, c["clip"], str(folder), call, boxes, tracks)
    return path


def picked(data_dir: Path) -> dict[str, dict[str, Any]]:
    """Clip -> its record's call, labels and picked source frames (pre, post)."""
    out = {}
    for split in records.splits(data_dir):
        for ex in records.open_split(data_dir, split):
            out[str(ex["id"])] = {
                "call": str(ex["action"]),
                "labels": np.asarray(ex["labels"], bool),
                "frames": (
                    np.asarray(ex["pre_frame_index"]).tolist(),
                    np.asarray(ex["post_frame_index"]).tolist(),
                ),
            }
    return out


def hand_literals(propositions: Sequence[str], label: np.ndarray) -> list[tuple[str, str]]:
    """(kind, object) of the hand literals of a phase label bool [2, N]; touching(hand, x)
    and touching(x, hand) count once."""
    out = []
    for n, prop in enumerate(propositions):
        name, args = kf.parse_proposition(prop)
        for sign, prefix in ((0, ""), (1, "not ")):
            if not label[sign, n]:
                continue
            if name == "touching" and args[0] == "hand":
                out.append((prefix + "touching", args[1]))
            elif name == "in" and args[1] == "hand":
                out.append((prefix + "in", args[0]))
    return out


def holds(kind: str, clip: Mapping[str, Any], obj: str, t: int) -> bool:
    """Whether a hand literal holds at frame t by the annotations."""
    touch = _in(clip["contact"].get(obj, []), t)
    held = _in(clip["held"].get(obj, []), t)
    return {"touching": touch, "not touching": not touch, "in": held, "not in": not held}[kind]


def evaluate(clips, by_rule, propositions) -> dict[str, dict[str, list[int]]]:
    """rule -> literal kind -> [frames where it holds, picked frames checked]."""
    shares = {r: {k: [0, 0] for k in KINDS} for r in by_rule}
    for rule, got in by_rule.items():
        for c in clips:
            rec = got.get(c["clip"])
            if rec is None:
                continue
            for phase in (0, 1):
                for kind, obj in hand_literals(propositions, rec["labels"][phase]):
                    for t in rec["frames"][phase]:
                        shares[rule][kind][0] += holds(kind, c, obj, t)
                        shares[rule][kind][1] += 1
    return shares


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=Path, required=True, help="the Something-Else clips")
    parser.add_argument("--k", type=int, default=4, help="keyframes per phase")
    parser.add_argument("--out", type=Path, default=None, help="scratch folder (a temp dir)")
    args = parser.parse_args(argv)
    clips = json.loads(ANNOTATIONS.read_text())["clips"]
    scratch = args.out or Path(tempfile.mkdtemp(prefix="real_clips-"))
    scratch.mkdir(parents=True, exist_ok=True)
    path = write_manifest(args.clips, clips, scratch)
    domain = twentybn.build_domain()
    by_rule, reports = {}, {}
    for name, rule in RULES.items():
        cfg = bd.BuildConfig(frames_per_phase=args.k, keyframe_rule=rule, val_fraction=0.0)
        listing = manifest.listing(path, domain.pddl)
        reports[name] = bd.build(listing, scratch / name, domain, cfg, progress=False)
        by_rule[name] = picked(scratch / name)
    print(f"picked source frames per clip (K = {args.k}), pre | post")
    for c in clips:
        cells = []
        for name in RULES:
            rec = by_rule[name].get(c["clip"])
            if rec is None:
                skip = next(r for r, ids in reports[name]["skipped"].items() if c["clip"] in ids)
                cells.append(f"{name}: skipped ({skip})")
            else:
                cells.append(f"{name}: {rec['frames'][0]} | {rec['frames'][1]}")
        print(f"  {c['clip']:>6} {c['template'][:44]:<44} " + "   ".join(cells))
    shares = evaluate(clips, by_rule, domain.pddl.propositions)
    print("\nshare of picked frames at which each hand literal holds (annotated contact)")
    print(f"  {'literal':<14}" + "".join(f"{r:>18}" for r in RULES))
    for kind in KINDS:
        row = ""
        for r in RULES:
            ok, n = shares[r][kind]
            row += f"{f'{ok}/{n}' + (f' = {ok / n:.2f}' if n else ''):>18}"
        print(f"  {kind + '(..)':<14}{row}")
    for name in RULES:
        c = reports[name]["counts"]
        skipped = {r: v for r, v in c["skipped_by_reason"].items() if v}
        print(f"{name}: written {c['written']} of {c['videos']}, skipped {skipped or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
