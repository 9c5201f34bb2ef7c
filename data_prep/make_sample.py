"""Write a small SSv2 + Something-Else data set with procedurally drawn scenes.

    python -m data_prep.make_sample --out DIR [--videos 60] [--defects] [--seed 0]
        [--naming long|short] [--seconds 3] [--width W]

See gp_jax/envs/twentybn/sample.py for what is generated.
"""

from __future__ import annotations

import argparse
import collections
import sys

from gp_jax.envs.twentybn.sample import make_sample


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m data_prep.make_sample",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--videos", type=int, default=60, help="number of listed videos")
    ap.add_argument("--defects", action="store_true", help="add the defects of real data")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--naming",
        choices=("long", "short"),
        default="long",
        help="label files: something-something-v2-*.json (long) or labels.json (short)",
    )
    ap.add_argument("--seconds", type=float, default=3.0, help="length of each video")
    ap.add_argument("--width", type=int, default=None, help="fix the width (default 427 or 320)")
    ap.add_argument("--texture", type=float, default=14.0, help="background texture amplitude")
    args = ap.parse_args(argv)
    try:
        manifest = make_sample(
            args.out,
            videos=args.videos,
            defects=args.defects,
            seed=args.seed,
            naming=args.naming,
            seconds=args.seconds,
            texture=args.texture,
            width=args.width,
        )
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    splits = collections.Counter(v["split"] for v in manifest["videos"].values())
    print(
        f"wrote {len(manifest['videos'])} videos to {args.out}: "
        + ", ".join(f"{k} {v}" for k, v in sorted(splits.items()))
    )
    if manifest["expected_skips"]:
        print("defects:", ", ".join(f"{k}={v}" for k, v in manifest["expected_skips"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
