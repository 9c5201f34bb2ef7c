"""Frame-level labels of SSv2 from the annotations alone: no video is read.

    python -m data_prep.export_labels --labels DIR --boxes PATH... --out FILE.jsonl.gz
        [--ssv2 DIR] [--videos DIR] [--frames-per-phase 4] [--keyframe-rule contact]
        [--val-fraction 0.15] [--split-seed 0] [--limit N] [--workers N] [--no-progress]

`--labels`: the SSv2 label files' folder (or `--ssv2 DIR`, whose `labels/` or itself holds
them); `--boxes`: Something-Else part files or their folder. Writes one JSON line per video
that `python -m data_prep.build_shards` with the same options would write (keyframe indices,
labels by name, after a header line: gp_jax/data/frame_labels.py) and `FILE.report.json`,
which lists every other video by the build's skip reason. `--videos DIR`: skip missing
videos as the build does (nothing is decoded).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from gp_jax.data import build_stages as stages
from gp_jax.data import frame_labels as fl
from gp_jax.data import keyframes as kf
from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import source, ssv2
from gp_jax.pddl import PddlError


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m data_prep.export_labels", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    d = stages.BuildConfig
    ap.add_argument("--labels", default=None, help="folder of the SSv2 label files")
    ap.add_argument("--ssv2", default=None, help="SSv2 root folder (its labels/ or itself)")
    ap.add_argument("--boxes", nargs="+", required=True, help="Something-Else box files/folders")
    ap.add_argument("--out", required=True, help="output file (JSON Lines, gzip)")
    ap.add_argument("--videos", default=None, help="<id>.webm folder: skip missing videos")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    for name, typ, default, text in (
        ("frames-per-phase", int, d.frames_per_phase, "K keyframes per phase"),
        ("keyframe-rule", kf.Rule, d.keyframe_rule, f"one of {kf.RULES}"),
        ("val-fraction", float, d.val_fraction, "share of the train pool held out as val"),
        ("split-seed", int, d.split_seed, None), ("limit", int, None, "at most N videos"),
        ("workers", int, 1, "processes picking keyframes"),
    ):  # fmt: skip
        ap.add_argument(f"--{name}", type=typ, default=default, help=text)
    args = ap.parse_args(argv)
    if (args.labels is None) == (args.ssv2 is None):
        ap.error("give the label files' folder: --labels DIR or --ssv2 DIR (one of them)")
    if args.frames_per_phase < 1:
        ap.error("--frames-per-phase must be at least 1")
    if not 0 <= args.val_fraction <= 1:
        ap.error("--val-fraction must lie in [0, 1]")
    out = Path(args.out)
    if out.is_dir() or not out.parent.is_dir():
        ap.error(f"--out {out}: expected a file in an existing folder")
    if args.videos is not None and not Path(args.videos).is_dir():
        ap.error(f"--videos {args.videos}: no such folder")
    return args


def main(argv: list[str] | None = None) -> int:
    from tqdm import tqdm

    args, t0 = parse_args(argv), time.perf_counter()
    config = stages.BuildConfig(
        frames_per_phase=args.frames_per_phase, val_fraction=args.val_fraction,
        split_seed=args.split_seed, limit=args.limit, workers=args.workers,
        keyframe_rule=args.keyframe_rule,
    )  # fmt: skip
    try:
        domain = twentybn.build_domain()
        labels = args.labels or ssv2.resolve_labels_dir(args.ssv2)
        size = sum(p.stat().st_size for p in ssv2.box_files(args.boxes))
        with tqdm(total=size, unit="B", unit_scale=True, desc="boxes",
                  disable=args.no_progress) as bar:  # fmt: skip
            listing = source.ssv2_listing(
                labels, args.videos or ".", args.boxes, domain, progress=bar.update
            )
        tracks = {o: c for c, o in (domain.categories or ssv2.DEFAULT_CATEGORIES).items()}
        report = fl.export_labels(
            listing, domain, config, args.out, tracks, args.videos is not None,
            not args.no_progress,
        )  # fmt: skip
    except (ssv2.Ssv2FormatError, stages.BuildError, PddlError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(fl.format_summary(report))
    print(f"labels: {args.out}  report: {fl.report_path(args.out)}  "
          f"({time.perf_counter() - t0:.1f} s)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
