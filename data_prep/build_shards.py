"""Build the 20BN records: raw SSv2 videos + Something-Else boxes -> sharded ArrayRecords.

    python -m data_prep.build_shards --ssv2 DIR --boxes PATH... --out DIR
        [--frames-per-phase K] [--workers N] [--resume] [--limit N]
        [--labels DIR] [--videos DIR] [--videos-per-shard N] [--jpeg-quality Q]
        [--runner direct|dataflow|flink|spark [BEAM PIPELINE OPTIONS...]]

`--ssv2` holds the label files (directly or under labels/) and the videos (directly, or
under videos/ or 20bn-something-something-v2/); `--labels` and `--videos` override.
`--boxes` takes bounding_box_smthsmth_part*.json files or folders holding them.
The domain (gp_jax.envs.twentybn.build_domain) is handed to the build. See
gp_jax/data/build.py for the steps and the report.

Without `--runner` the build runs here in `--workers` processes (no Beam needed). With
`--runner` it runs as an Apache Beam pipeline (`pip install -e '.[beam]'`,
gp_jax/data/beam_build.py); every option this command does not know goes to Beam
(`--direct_num_workers=8`, `--project=...`, `--flink_master=...`). Records and report are
the same either way.
"""

from __future__ import annotations

import argparse
import sys

from gp_jax.data import build as bd
from gp_jax.data import ssv2
from gp_jax.envs import twentybn


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m data_prep.build_shards",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,  # an unknown option goes to Beam whole, never as an abbreviation
    )
    ap.add_argument("--ssv2", required=True, help="SSv2 root folder")
    ap.add_argument("--boxes", nargs="+", required=True, help="Something-Else box files/folders")
    ap.add_argument("--out", required=True, help="output data directory")
    ap.add_argument("--labels", default=None, help="folder of the label files")
    ap.add_argument("--videos", default=None, help="folder of the <id>.webm videos")
    ap.add_argument(
        "--frames-per-phase",
        type=int,
        default=bd.BuildConfig.frames_per_phase,
        help="K: keyframes kept before and after the action",
    )
    ap.add_argument("--workers", type=int, default=1, help="decoding processes")
    ap.add_argument("--resume", action="store_true", help="continue an interrupted build")
    ap.add_argument("--limit", type=int, default=None, help="process at most N videos")
    ap.add_argument("--videos-per-shard", type=int, default=bd.BuildConfig.videos_per_shard)
    ap.add_argument("--jpeg-quality", type=int, default=bd.BuildConfig.jpeg_quality)
    ap.add_argument("--val-fraction", type=float, default=bd.BuildConfig.val_fraction)
    ap.add_argument("--split-seed", type=int, default=bd.BuildConfig.split_seed)
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    ap.add_argument(
        "--runner",
        choices=("direct", "dataflow", "flink", "spark"),
        default=None,
        help="run as an Apache Beam pipeline on this runner (default: the local build)",
    )
    args, rest = ap.parse_known_args(argv)
    if rest and args.runner is None:
        ap.error(f"unrecognized arguments: {' '.join(rest)} (Beam options need --runner)")
    args.pipeline_args = rest
    return args


def main(argv: list[str] | None = None, domain: bd.Domain | None = None) -> int:
    args = parse_args(argv)
    if args.frames_per_phase < 1:
        print("error: --frames-per-phase must be at least 1", file=sys.stderr)
        return 2
    config = bd.BuildConfig(
        frames_per_phase=args.frames_per_phase,
        jpeg_quality=args.jpeg_quality,
        val_fraction=args.val_fraction,
        split_seed=args.split_seed,
        videos_per_shard=args.videos_per_shard,
        workers=args.workers,
        limit=args.limit,
    )
    try:
        labels_dir = args.labels or ssv2.resolve_labels_dir(args.ssv2)
        videos_dir = args.videos or ssv2.resolve_videos_dir(args.ssv2)
        domain = domain or twentybn.build_domain()
        if args.runner is None:
            report = bd.build(
                labels_dir, videos_dir, args.boxes, args.out, domain=domain, config=config,
                resume=args.resume, progress=not args.no_progress,
            )  # fmt: skip
        else:
            try:
                from gp_jax.data import beam_build
            except ImportError as e:  # Beam not installed: say how to get it
                raise bd.BuildError(str(e)) from e
            report = beam_build.build_beam(
                labels_dir, videos_dir, args.boxes, args.out, domain=domain, config=config,
                resume=args.resume, progress=not args.no_progress, runner=args.runner,
                pipeline_args=args.pipeline_args,
            )  # fmt: skip
    except (ssv2.Ssv2FormatError, bd.BuildError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(bd.format_summary(report))
    print(f"report: {args.out}/{bd.REPORT_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
