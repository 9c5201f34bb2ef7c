"""Build records: videos + boxes -> sharded ArrayRecords, from a manifest or from 20BN.

    python -m data_prep.build_shards --manifest FILE --domain domain.pddl --problem problem.pddl
        --out DIR [--volatile P ...] [--derived P ...] [--frame stated|closure]
        [--visible-predicate visible] [--touching-predicate touching] [COMMON OPTIONS]
    python -m data_prep.build_shards --ssv2 DIR --boxes PATH... --out DIR [COMMON OPTIONS]
        [--labels DIR] [--videos DIR] [--write-manifest FILE]

    COMMON OPTIONS: [--frames-per-phase K] [--workers N] [--resume] [--limit N]
        [--videos-per-shard N] [--jpeg-quality Q] [--val-fraction F] [--split-seed S]
        [--runner direct|dataflow|flink|spark [BEAM PIPELINE OPTIONS...]]

`--manifest`: a JSON Lines file, one video per line (gp_jax/data/manifest.py, the schema
gp_jax/data/schemas/manifest.schema.json) over the user's domain; bad lines are skipped
with their line number in the report. `--ssv2` holds the label files (directly or under
labels/) and the videos (directly, or under videos/ or 20bn-something-something-v2/);
`--labels` and `--videos` override; `--boxes` takes bounding_box_smthsmth_part*.json files
or folders holding them; the 20BN domain and template map
(gp_jax.envs.twentybn.build_domain) give the calls. `--write-manifest FILE` writes the
20BN videos as a manifest instead of building (the same records come from either).
See gp_jax/data/build.py for the steps and the report.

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
from gp_jax.data import keyframes as kf
from gp_jax.data import manifest, ssv2
from gp_jax.pddl import PddlError


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m data_prep.build_shards",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,  # an unknown option goes to Beam whole, never as an abbreviation
    )
    ap.add_argument("--manifest", default=None, help="JSON Lines manifest of the videos")
    ap.add_argument("--domain", default=None, help="PDDL domain of the manifest's calls")
    ap.add_argument("--problem", default=None, help="PDDL problem (the objects)")
    ap.add_argument("--volatile", nargs="*", default=[], help="volatile predicates")
    ap.add_argument("--derived", nargs="*", default=[], help="derived predicates")
    ap.add_argument("--frame", choices=("stated", "closure"), default="stated", help="frame rule")
    ap.add_argument("--visible-predicate", default="visible", help="holds iff a box is there")
    ap.add_argument("--touching-predicate", default="touching", help="false if boxes disjoint")
    ap.add_argument("--ssv2", default=None, help="SSv2 root folder")
    ap.add_argument("--boxes", nargs="+", default=None, help="Something-Else box files/folders")
    ap.add_argument("--write-manifest", default=None, help="write the SSv2 videos as a manifest")
    ap.add_argument("--out", default=None, help="output data directory")
    ap.add_argument("--labels", default=None, help="folder of the label files")
    ap.add_argument("--videos", default=None, help="folder of the <id>.webm videos")
    ap.add_argument(
        "--frames-per-phase",
        type=int,
        default=bd.BuildConfig.frames_per_phase,
        help="K: keyframes kept before and after the action",
    )
    ap.add_argument(
        "--keyframe-rule",
        choices=kf.RULES,
        default=bd.BuildConfig.keyframe_rule.name,
        help="contact: hand literals need box evidence of contact; overlap: the first rule",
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
    if args.manifest is not None:
        if args.ssv2 or args.boxes or args.write_manifest:
            ap.error(
                "--manifest builds a manifest; --ssv2, --boxes and --write-manifest are 20BN's"
            )
        if not (args.domain and args.problem):
            ap.error("--manifest needs --domain and --problem (the PDDL of its calls)")
    elif not (args.ssv2 and args.boxes):
        ap.error("give --manifest FILE --domain D --problem P, or --ssv2 DIR --boxes PATH...")
    if args.out is None and args.write_manifest is None:
        ap.error("--out DIR is required")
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
        keyframe_rule=kf.Rule(args.keyframe_rule),
    )
    try:
        if args.manifest is not None:
            domain = domain or bd.domain_from_files(
                args.domain, args.problem, args.volatile, args.derived, args.frame,
                args.visible_predicate, args.touching_predicate,
            )  # fmt: skip
            source = {"manifest_path": args.manifest}
        else:
            labels_dir = args.labels or ssv2.resolve_labels_dir(args.ssv2)
            videos_dir = args.videos or ssv2.resolve_videos_dir(args.ssv2)
            if domain is None:
                from gp_jax.envs import twentybn

                domain = twentybn.build_domain()
            if args.write_manifest:
                listing = bd.ssv2_listing(labels_dir, videos_dir, args.boxes, domain)
                n = manifest.write_manifest(listing, domain.pddl.objects, args.write_manifest)
                skipped = {r: len(v) for r, v in listing.skipped.items() if v}
                print(
                    f"manifest: {args.write_manifest}, {n} videos (left out: {skipped or 'none'})"
                )
                return 0
            source = {"labels_dir": labels_dir, "videos_dir": videos_dir, "box_paths": args.boxes}
        kwargs = dict(
            domain=domain, config=config, resume=args.resume, progress=not args.no_progress
        )
        if args.runner is None:
            build = bd.build_manifest if args.manifest is not None else bd.build
            report = build(**source, out=args.out, **kwargs)
        else:
            try:
                from gp_jax.data import beam_build
            except ImportError as e:  # Beam not installed: say how to get it
                raise bd.BuildError(str(e)) from e
            build = beam_build.build_beam_manifest if args.manifest else beam_build.build_beam
            report = build(
                **source, out=args.out, runner=args.runner, pipeline_args=args.pipeline_args,
                **kwargs,
            )  # fmt: skip
    except (ssv2.Ssv2FormatError, manifest.ManifestError, bd.BuildError, PddlError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(bd.format_summary(report))
    print(f"report: {args.out}/{bd.REPORT_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
