"""Time and peak memory of reading one Something-Else part file of the real size.

    python -m benchmarks.read_boxes [--videos 45000] [--frames 40] [--boxes 3] [--keep 0.75]
        [--impl stream whole export] [--part FILE]

Writes a generated part (45,000 videos of 40 frame records with 3 boxes each, in the real
files' layout: about 0.96 GB) unless `--part` names one, then reads it in a fresh process per
reader and prints wall time and the peak resident memory of that whole process:

    stream  `gp_jax.envs.twentybn.ssv2.read_boxes` (one video's JSON at a time)
    whole   `json.load` of the whole file, then the same per-video conversion (the reader
            before streaming)
    export  `python -m data_prep.export_labels` over the part, with generated label files
            that list the `--keep` share of its videos under modelled templates (reading,
            keyframes of every listed video, the gzip JSON Lines written)

`--keep` is the share of the part's videos the build asks for (candidates).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

OBJECTS = ("hand", "a", "b", "c")
IMPLS = ("stream", "whole", "export")


def write_part(path: Path, videos: int, frames: int, boxes: int, seed: int = 0) -> int:
    """Writes a part file video by video (never whole in memory); returns its size in bytes."""
    rng = np.random.default_rng(seed)
    ids = rng.choice(np.arange(1, 220_848), videos, replace=False)
    cats = ("hand", "0000", "0001", "0002")
    nouns = ("cup", "pen", "box", "bottle", "phone", "book")
    with open(path, "w") as f:
        f.write("{")
        for n, vid in enumerate(ids):
            xy = np.round(rng.uniform(-10, 430, (frames, boxes, 4)), 2)
            recs = []
            for t in range(frames):
                labels = [
                    {
                        "box2d": dict(zip(("x1", "y1", "x2", "y2"), xy[t, b].tolist(), strict=True)),
                        "category": "hand" if b == 0 else nouns[b],
                        "gt_annotation": "object hand" if b == 0 else f"object {b - 1}",
                        "standard_category": cats[b % 4],
                    }
                    for b in range(boxes)
                ]  # fmt: skip
                recs.append(
                    {
                        "name": f"{vid}/{t + 1:04d}.jpg",
                        "labels": labels,
                        "gt_placeholders": list(nouns[1:boxes]),
                        "nr_instances": boxes,
                    }
                )
            f.write(("" if n == 0 else ", ") + json.dumps(str(vid)) + ": " + json.dumps(recs))
        f.write("}")
    return path.stat().st_size


def _keep_ids(path: Path, share: float) -> set[str] | None:
    if share >= 1:
        return None
    from gp_jax.envs.twentybn import ssv2

    seen: set[str] = set()
    for _ in ssv2.iter_boxes([path], OBJECTS, keep=(), seen=seen):
        pass
    ids = sorted(seen)
    rng = np.random.default_rng(1)
    return {ids[i] for i in rng.permutation(len(ids))[: int(round(share * len(ids)))]}


def write_labels(folder: Path, ids: list[str], seed: int = 2) -> None:
    """SSv2 label files listing `ids` as official train videos, each under a modelled
    template drawn at random with placeholders for its slots."""
    from gp_jax.envs.twentybn import ssv2, templates

    modelled = [n for n in sorted(templates.TEMPLATES) if n not in templates.EXCLUDED]
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "labels.json").write_text(json.dumps(
        {t: str(n) for t, n in templates.class_ids().items()}))  # fmt: skip
    entries = []
    for vid, j in zip(ids, rng.integers(0, len(modelled), len(ids)), strict=True):
        name = templates.TEMPLATES[modelled[j]]
        things = ["thing"] * ssv2.num_slots(name)
        entries.append({"id": vid, "label": name, "template": name, "placeholders": things})
    (folder / "train.json").write_text(json.dumps(entries))


def _cpu_seconds() -> float:
    """User + system CPU seconds of this process (steadier than wall time on a busy machine)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def measure(path: Path, impl: str, share: float, labels: Path | None = None) -> dict:
    """Reads `path` with `impl` in this process; wall seconds and this process's peak RSS."""
    from gp_jax.envs.twentybn import ssv2

    cpu0 = _cpu_seconds()
    if impl == "export":
        from data_prep import export_labels

        out = labels / "frame_labels.jsonl.gz"
        t = time.perf_counter()
        argv = ["--labels", str(labels), "--boxes", str(path), "--out", str(out), "--no-progress"]
        with contextlib.redirect_stdout(sys.stderr):
            export_labels.main(argv)
        seconds = time.perf_counter() - t
        report = json.loads(out.with_name("frame_labels.report.json").read_text())
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        return {"impl": impl, "seconds": seconds, "cpu_seconds": _cpu_seconds() - cpu0,
                "peak_rss_bytes": peak, "videos": report["counts"]["exported"], "frames": None}  # fmt: skip
    keep = _keep_ids(path, share)  # before timing: what the plan knows from the label files
    cpu0, t = _cpu_seconds(), time.perf_counter()
    if impl == "stream":
        out = ssv2.read_boxes([path], OBJECTS, keep=keep)
    else:
        data = ssv2.load_json(path)
        out = {
            v: ssv2.parse_video_boxes(path, v, r, OBJECTS)
            for v, r in data.items()
            if keep is None or v in keep
        }
        del data
    seconds, cpu = time.perf_counter() - t, _cpu_seconds() - cpu0
    frames = sum(vb.frames.size for vb in out.values())
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: kB
    return {"impl": impl, "seconds": seconds, "cpu_seconds": cpu, "peak_rss_bytes": peak,
            "videos": len(out), "frames": frames}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--videos", type=int, default=45_000)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--boxes", type=int, default=3)
    ap.add_argument("--keep", type=float, default=0.75, help="share of videos converted")
    ap.add_argument("--impl", nargs="+", default=["stream", "whole"], choices=IMPLS)
    ap.add_argument("--part", default=None, help="an existing part file to read instead")
    ap.add_argument("--measure", default=None, help=argparse.SUPPRESS)  # child process
    ap.add_argument("--labels", default=None, help=argparse.SUPPRESS)  # child: label folder
    args = ap.parse_args(argv)
    if args.measure:
        labels = Path(args.labels) if args.labels else None
        print(json.dumps(measure(Path(args.part), args.measure, args.keep, labels)))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        part = Path(args.part) if args.part else Path(tmp) / "bounding_box_smthsmth_part1.json"
        if not args.part:
            t = time.perf_counter()
            size = write_part(part, args.videos, args.frames, args.boxes)
            print(f"generated {part.name}: {args.videos:,} videos x {args.frames} frames x "
                  f"{args.boxes} boxes, {size / 1e9:.2f} GB in {time.perf_counter() - t:.0f} s")  # fmt: skip
        size = part.stat().st_size
        labels = Path(tmp) / "labels"
        if "export" in args.impl:
            ids = _keep_ids(part, args.keep)
            write_labels(labels, sorted(ids if ids is not None else _keep_ids(part, 0.0) or ()))
        rows = []
        for impl in args.impl:
            cmd = [sys.executable, "-m", "benchmarks.read_boxes", "--measure", impl,
                   "--part", str(part), "--keep", str(args.keep), "--labels", str(labels)]  # fmt: skip
            res = subprocess.run(cmd, capture_output=True, text=True, check=True)
            rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
        print()
        print("| reader | seconds | CPU seconds | MB/s | peak RSS (whole process) | videos kept "
              "| frames |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: |")  # fmt: skip
        for r in rows:
            frames = "" if r["frames"] is None else f"{r['frames']:,}"
            print(f"| {r['impl']} | {r['seconds']:.1f} | {r['cpu_seconds']:.1f} | "
                  f"{size / 1e6 / r['seconds']:.0f} | "
                  f"{r['peak_rss_bytes'] / 1e9:.2f} GB | {r['videos']:,} | {frames} |")  # fmt: skip
        print(json.dumps({"part_bytes": size, "rows": rows}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
