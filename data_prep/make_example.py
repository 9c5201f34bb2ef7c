"""Write the worked example: a small domain of its own and videos in the manifest format.

    python -m data_prep.make_example --out DIR [--videos 40] [--seconds 1.0] [--seed 0]

DIR gets domain.pddl, problem.pddl, manifest.jsonl, videos/, boxes/, frames/ and predict/
(see gp_jax/data/example.py); BUILD.md walks it through build, training and prediction:

    python -m data_prep.build_shards --manifest DIR/manifest.jsonl --domain DIR/domain.pddl \\
        --problem DIR/problem.pddl --volatile visible --out DIR-records
"""

from __future__ import annotations

import argparse
import sys

from gp_jax.data.example import make_example


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m data_prep.make_example",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--videos", type=int, default=40, help="number of videos (>= 4)")
    ap.add_argument(
        "--seconds", type=float, default=1.0, help="length of each video (at least 6 frames)"
    )
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        made = make_example(args.out, videos=args.videos, seconds=args.seconds, seed=args.seed)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {len(made['videos'])} videos of {made['num_frames']} frames to {args.out}")
    print(f"manifest: {args.out}/manifest.jsonl")
    return 0


if __name__ == "__main__":
    sys.exit(main())
