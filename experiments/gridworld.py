"""Gridworld: Oracle vs DNF CE vs Half DNF vs DNF WCE (and DNF CE with the paper's
unshared labels), tested against full states.

```
python -m experiments.gridworld                      # the full run (generates its data)
python -m experiments.gridworld --quick              # a ~2-minute smoke test
python -m experiments.gridworld --config.num_epochs=8 --config.models=oracle,dnf_ce
```

Writes ``report.md``, ``f1.png`` and ``results.json`` into the workdir, one
folder per model under ``models/`` (checkpoints, metrics.jsonl, TensorBoard),
and prints the headline table. See `gp_jax.envs.gridworld.experiment`.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from gp_jax import configs
from gp_jax.envs.gridworld import experiment


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.gridworld",
        description="Train and test the Gridworld models (full vs partial labels).",
        epilog="Any config value can be set with --config.KEY=VALUE "
        "(e.g. --config.num_epochs=8, --config.data.train=2000).",
    )
    parser.add_argument("--workdir", default=None, help="default: runs/gridworld[-quick]")
    parser.add_argument("--quick", action="store_true", help="1,000 actions, 3 epochs")
    parser.add_argument("--no-progress", action="store_true", help="hide progress bars")
    args, rest = parser.parse_known_args(argv)
    try:
        overrides = configs.split_overrides(rest)
    except ValueError as e:
        parser.error(str(e))
    config = experiment.get_config()
    if args.quick:
        config = experiment.quick(config)
    if args.no_progress:
        config.progress = False
    try:
        experiment.apply_overrides(config, overrides)
    except ValueError as e:
        parser.error(str(e))
    workdir = args.workdir or ("runs/gridworld-quick" if args.quick else "runs/gridworld")
    summary = experiment.run(config, workdir)
    print(experiment.format_table(summary))
    print(f"report: {workdir}/report.md, plot: {workdir}/f1.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
