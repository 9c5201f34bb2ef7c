"""Closed-loop task planning on Gridworld: closed vs open loop, predicted vs perfect states.

```
python -m experiments.closed_loop --checkpoint DIR [--episodes 100 --fail 0.2 \
    --disturb 0.05 --seed 0] [--workdir DIR]
python -m experiments.closed_loop --perceiver true     # perfect perceiver only
```

Writes ``report.md``, ``episode.png`` and ``episodes.jsonl`` into the workdir
(see `gp_jax.closed_loop.experiment`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from gp_jax.closed_loop.experiment import ExperimentConfig, ExperimentError, run_experiment


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.closed_loop",
        description="Closed- vs open-loop planning on Gridworld with action failures and "
        "disturbances, from a trained classifier's predictions and from the true state.",
    )
    parser.add_argument("--checkpoint", default=None, help="Gridworld checkpoint folder")
    parser.add_argument(
        "--perceiver",
        choices=("auto", "true"),
        default="auto",
        help="auto: the checkpoint's classifier (if given) and the perfect perceiver; "
        "true: the perfect perceiver only",
    )
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--fail", type=float, default=0.2, help="action failure probability p")
    parser.add_argument("--disturb", type=float, default=0.05, help="disturbance probability q")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-steps", type=int, default=60, help="step budget per episode")
    parser.add_argument(
        "--goal", action="append", default=None, help="goal formula (repeatable); default :goal"
    )
    parser.add_argument(
        "--start",
        choices=("random", "init"),
        default="random",
        help="episode starts: random consistent states, or the problem's :init",
    )
    parser.add_argument(
        "--retries",
        type=int,
        default=None,
        help="closed loop: give an action up after this many futile tries in a row "
        "(default: never)",
    )
    parser.add_argument("--strategy", choices=("bfs", "astar", "greedy"), default="bfs")
    parser.add_argument("--threshold", type=float, default=0.5)
    parser.add_argument("--image-size", type=int, default=None)
    parser.add_argument(
        "--perceive-static",
        action="store_true",
        help="perceive static propositions too (default: take them from the problem's :init)",
    )
    parser.add_argument(
        "--project",
        action="store_true",
        help="also run the classifier snapped to the most likely consistent Gridworld state",
    )
    parser.add_argument("--workdir", default="runs/closed_loop")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    config = ExperimentConfig(
        episodes=args.episodes,
        fail=args.fail,
        disturb=args.disturb,
        seed=args.seed,
        max_steps=args.max_steps,
        goals=tuple(args.goal or ()),
        checkpoint=None if args.perceiver == "true" else args.checkpoint,
        strategy=args.strategy,
        threshold=args.threshold,
        image_size=args.image_size,
        fill_static=not args.perceive_static,
        project=args.project,
        start=args.start,
        max_retries=args.retries,
    )
    try:
        out = run_experiment(config, args.workdir, progress=not args.no_progress)
    except (ExperimentError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for name, s in out["summaries"].items():
        print(
            f"{name:>18}: success {s['success_rate']:.0%}, steps {s['mean_steps']:.2f}, "
            f"re-plans {s['mean_replans']:.2f}, wrong props/perceive "
            f"{s['perception_errors_per_step']:.2f}"
        )
    print(f"wrote {out['report']}, {out['figure']}, {out['episodes']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
