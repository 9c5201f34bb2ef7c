"""Closed-loop task planning on Gridworld: closed vs open loop, predicted vs perfect states.

```
python -m experiments.closed_loop --config.checkpoint=DIR [--config.episodes=100 \
    --config.loop.fail=0.2 --config.loop.disturb=0.05 --config.seed=0] [--workdir DIR]
python -m experiments.closed_loop --config.perceiver=true     # perfect perceiver only
```

Writes ``report.md``, ``episode.png`` and ``episodes.jsonl`` into the workdir; the values
(and what each means) are in ``configs/closed_loop.py``, the library is
`gp_jax.closed_loop.experiment`. The flags before this release (``--checkpoint``,
``--episodes``, ``--fail``, ``--goal`` ...) still work, with a warning.
"""

from __future__ import annotations

import sys
from pathlib import Path

from absl import app, flags

from gp_jax import configs
from gp_jax.closed_loop.experiment import ClosedLoopExperiment, ExperimentError

# the flags before the config file: old spelling -> its config key (one release)
_ALIASES = {
    "--checkpoint": "--config.checkpoint",
    "--perceiver": "--config.perceiver",
    "--episodes": "--config.episodes",
    "--fail": "--config.loop.fail",
    "--disturb": "--config.loop.disturb",
    "--seed": "--config.seed",
    "--max-steps": "--config.loop.max_steps",
    "--start": "--config.start",
    "--retries": "--config.loop.max_retries",
    "--strategy": "--config.loop.strategy",
    "--threshold": "--config.loop.threshold",
    "--image-size": "--config.image_size",
    "--goal": "--config.goals",
}
_SWITCHES = {
    "--perceive-static": "--config.fill_static=false",
    "--project": "--config.project=true",
}


def _join_goals(argv: list[str]) -> list[str]:
    """Old repeated ``--goal G``: one ``--config.goals=G1;G2``."""
    goals, rest, i = [], [], 0
    while i < len(argv):
        if argv[i] == "--goal" and i + 1 < len(argv):
            goals.append(argv[i + 1])
            i += 2
            continue
        if argv[i].startswith("--goal="):
            goals.append(argv[i].partition("=")[2])
        else:
            rest.append(argv[i])
        i += 1
    return rest + ([f"--goal={';'.join(goals)}"] if goals else [])


sys.argv[1:] = _join_goals(sys.argv[1:])
_CONFIG = configs.define_config_flag(
    Path(__file__).parents[1] / "configs" / "closed_loop.py", _ALIASES, _SWITCHES
)
_WORKDIR = flags.DEFINE_string("workdir", "runs/closed_loop", "output folder")
_NO_PROGRESS = flags.DEFINE_bool("no-progress", False, "hide progress bars")


def main(argv: list[str]) -> int:
    config = configs.command_config(_CONFIG, argv, _NO_PROGRESS.value, ClosedLoopExperiment.name)
    try:
        out = ClosedLoopExperiment().run(config, _WORKDIR.value)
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
    app.run(lambda argv: sys.exit(main(argv)))
