"""Build the Gridworld records: ``python -m data_prep.gridworld --out DIR``.

Samples ground actions and their consistent (pre, post) states, renders both,
and writes the splits ``train``, ``train_extra`` (Half DNF's second half), ``test`` and
``val`` (what the experiment calibrates on) in the gp_jax record schema (K = 1 frame per
side, full ``state``).
"""

from __future__ import annotations

import argparse
import json
import time

from gp_jax.envs.gridworld import dataset


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m data_prep.gridworld", description=__doc__)
    ap.add_argument("--out", required=True, help="output data directory")
    ap.add_argument("--train", type=int, default=10000, help="training actions")
    ap.add_argument(
        "--extra", type=int, default=None, help="train_extra actions (default: as many as --train)"
    )
    ap.add_argument("--test", type=int, default=10000, help="test actions")
    ap.add_argument("--val", type=int, default=2000, help="validation actions (0: none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=int, default=dataset.IMAGE_SIZE, help="image side in pixels")
    ap.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    args = ap.parse_args(argv)
    for name in ("train", "test", "val", "size"):
        if getattr(args, name) < (1 if name == "size" else 0):
            ap.error(f"--{name} must be positive, got {getattr(args, name)}")
    extra = args.train if args.extra is None else args.extra
    t0 = time.perf_counter()
    meta = dataset.build(
        args.out,
        {"train": args.train, "train_extra": extra, "test": args.test, "val": args.val},
        seed=args.seed,
        size=args.size,
        progress=not args.no_progress,
    )
    seconds = time.perf_counter() - t0
    total = sum(meta["split_sizes"].values())
    print(
        f"wrote {json.dumps(meta['split_sizes'])} to {args.out} in {seconds:.1f} s "
        f"({total / seconds:.0f} examples/s); sampler: {json.dumps(meta['sampler'])}"
    )


if __name__ == "__main__":
    main()
