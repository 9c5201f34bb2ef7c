"""Build records: videos + boxes -> sharded ArrayRecords, from a manifest or from 20BN.

    python -m data_prep.build_shards --manifest FILE --domain D.pddl --problem P.pddl --out DIR
        [--volatile P ...] [--derived P ...] [--frame stated|closure] [OPTIONS]
    python -m data_prep.build_shards --ssv2 DIR --boxes PATH... --out DIR [--labels DIR]
        [--videos DIR] [--write-manifest FILE] [OPTIONS]
    OPTIONS: --workers N, --resume, --limit N, --frames-per-phase K, ... (see --help), and
        --runner direct|dask|dataflow|flink|spark [--dask-address tcp://HOST:PORT] [BEAM FLAGS]

`--manifest`: JSON Lines, one video per line (gp_jax/data/manifest.py); `--ssv2`, `--boxes`:
SSv2 and Something-Else with the 20BN domain (`--write-manifest`: as a manifest). `--out`: a
folder or a URL on any Beam filesystem. Steps, report: gp_jax/data/build.py. `--runner`: a Beam
pipeline (unknown options go to Beam); dask: `--dask-address`, or a cluster of `--workers`.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

from gp_jax.data import build as bd
from gp_jax.data import build_stages as stages
from gp_jax.data import keyframes as kf
from gp_jax.data import manifest
from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import source, ssv2
from gp_jax.pddl import PddlError, PddlLimits


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m data_prep.build_shards", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,  # an unknown option goes to Beam whole, never as an abbreviation
    )  # fmt: skip
    add, d = ap.add_argument, bd.BuildConfig
    for name, nargs, default, text in (
        ("manifest", None, None, "JSON Lines manifest of the videos"),
        ("domain", None, None, "PDDL domain of the calls"), ("problem", None, None, "its objects"),
        ("volatile", "*", [], "volatile predicates"), ("derived", "*", [], "derived predicates"),
        ("visible-predicate", None, "visible", "holds iff a box is there"),
        ("touching-predicate", None, "touching", "false if boxes are disjoint"),
        ("ssv2", None, None, "SSv2 root folder"), ("boxes", "+", None, "Something-Else boxes"),
        ("write-manifest", None, None, "write the SSv2 videos as a manifest"),
        ("out", None, None, "output folder, or a URL on a Beam filesystem (gs://...)"),
        ("labels", None, None, "label files' folder"), ("videos", None, None, "<id>.webm folder"),
        ("dask-address", None, None, "--runner dask: the scheduler (tcp://HOST:PORT)"),
    ):  # fmt: skip
        add(f"--{name}", nargs=nargs, default=default, help=text)
    add("--frame", choices=("stated", "closure"), default="stated", help="frame rule")
    add("--pddl-limit", action="append", default=[], metavar="NAME=N",
        help="raise a grounding limit of the domain (PddlLimits: propositions, ground_actions, "
        "dnf_terms, label_cases, formula_size); repeat for several")  # fmt: skip
    add("--resume", action="store_true", help="continue an interrupted build")
    add("--no-progress", action="store_true", help="no progress bar")
    for name, typ, default, text in (
        ("frames-per-phase", int, d.frames_per_phase, "K keyframes per phase"),
        ("workers", int, 1, "decoding processes (--runner dask: local workers)"),
        ("limit", int, None, "process at most N videos"),
        ("videos-per-shard", int, d.videos_per_shard, None), ("split-seed", int, d.split_seed, None),
        ("jpeg-quality", int, d.jpeg_quality, None), ("val-fraction", float, d.val_fraction, None),
        ("keyframe-rule", kf.Rule, d.keyframe_rule, f"one of {kf.RULES}: contact (default) needs "
         "box evidence of contact for hand literals; overlap is the first rule"),
    ):  # fmt: skip
        add(f"--{name}", type=typ, default=default, help=text)
    add("--runner", choices=stages.RUNNERS[1:], default=None, help="an Apache Beam runner")
    args, rest = ap.parse_known_args(argv)
    if rest and args.runner is None:
        ap.error(f"unrecognized arguments: {' '.join(rest)} (Beam options need --runner)")
    if args.frames_per_phase < 1:
        ap.error("--frames-per-phase must be at least 1")
    if args.dask_address and args.runner != "dask":
        ap.error("--dask-address needs --runner dask")
    if args.manifest is not None:
        if args.ssv2 or args.boxes or args.write_manifest:
            ap.error("--manifest builds a manifest; --ssv2, --boxes, --write-manifest are 20BN's")
        if not (args.domain and args.problem):
            ap.error("--manifest needs --domain and --problem (the PDDL of its calls)")
    elif not (args.ssv2 and args.boxes):
        ap.error("give --manifest FILE --domain D --problem P, or --ssv2 DIR --boxes PATH...")
    if args.out is None and args.write_manifest is None:
        ap.error("--out DIR is required")
    if args.pddl_limit and args.manifest is None:
        ap.error("--pddl-limit is for a manifest's --domain (the 20BN domain fits the defaults)")
    try:
        args.pddl_limits = PddlLimits.from_overrides(args.pddl_limit)
    except ValueError as e:
        ap.error(f"--pddl-limit: {e}")
    args.pipeline_args = rest
    return args


def main(argv: list[str] | None = None, domain: bd.Domain | None = None) -> int:
    args, t_start = parse_args(argv), time.perf_counter()
    fields = [f.name for f in dataclasses.fields(bd.BuildConfig)]
    config = bd.BuildConfig(**{k: getattr(args, k) for k in fields})
    try:
        runner = bd.Runner(args.runner or "local", tuple(args.pipeline_args), args.dask_address)
        if args.manifest is not None:
            domain = domain or stages.domain_from_files(
                args.domain, args.problem, args.volatile, args.derived, args.frame,
                args.visible_predicate, args.touching_predicate, args.pddl_limits,
            )  # fmt: skip
            listing = manifest.listing(args.manifest, domain.pddl)
        else:
            domain = domain or twentybn.build_domain()
            labels = args.labels or ssv2.resolve_labels_dir(args.ssv2)
            videos = args.videos or ssv2.resolve_videos_dir(args.ssv2)
            with_boxes = runner.name == "local" or bool(args.write_manifest)
            listing = source.ssv2_listing(labels, videos, args.boxes, domain, with_boxes)
            if args.write_manifest:
                n = manifest.write_manifest(listing, domain.pddl.objects, args.write_manifest)
                left = {r: len(v) for r, v in listing.skipped.items() if v}
                print(f"manifest: {args.write_manifest}, {n} videos (left out: {left or 'none'})")
                return 0
        progress = not args.no_progress
        report = bd.build(listing, args.out, domain, config, runner, args.resume, progress, t_start)
    except (ssv2.Ssv2FormatError, manifest.ManifestError, bd.BuildError, PddlError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(stages.format_summary(report))
    print(f"report: {args.out}/{stages.REPORT_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
