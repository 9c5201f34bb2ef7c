"""Throughput and memory of a 20BN training configuration on real batches.

    python -m benchmarks.experiment_20bn --data-dir DATA [--steps 5] [--warmup 1] \\
        [--loss wce] [--config.KEY=VALUE ...]

Uses the config of ``python -m experiments.20bn_{loss}`` (the paper's: ResNet-50 stride-16
frozen backbone, 2048-wide head, batch 32 WCE / 16 CE) with the same ``--config.*``
overrides, e.g. ``--config.batch_size=2`` on a CPU. Prints examples/s overall and per device,
seconds per step, the host pipeline's examples/s (one process), the time of the first
(compiling) steps, peak host RSS and peak device memory where the backend reports it, and the
hours one epoch of ``--epoch-examples`` training videos would take at that speed.
Timings on a shared machine are noisy: say so when quoting them.
"""

from __future__ import annotations

import argparse
import json
import sys

from experiments import twentybn
from gp_jax import configs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.experiment_20bn")
    ap.add_argument("--data-dir", required=True, help="records of data_prep.build_shards")
    ap.add_argument("--loss", choices=twentybn.LOSSES, default="wce")
    ap.add_argument("--steps", type=int, default=5, help="timed steps")
    ap.add_argument("--warmup", type=int, default=1, help="untimed first steps (compile)")
    ap.add_argument("--epoch-examples", type=int, default=100_000,
                    help="training videos per epoch for the projection")  # fmt: skip
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    args, rest = ap.parse_known_args(argv)
    config = twentybn.get_config(args.loss)
    config.progress = False
    bad = [r for r in rest if not r.startswith("--config.")]
    if bad:
        ap.error(f"unrecognized arguments {bad}")
    try:
        configs.apply_overrides(config, configs.split_overrides(rest))
        out = twentybn.benchmark(config, args.data_dir, args.steps, args.warmup)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    out["epoch_hours_projected"] = args.epoch_examples / out["examples_per_second"] / 3600
    out["epoch_examples"] = args.epoch_examples
    for k, v in out.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
