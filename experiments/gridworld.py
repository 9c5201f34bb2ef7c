"""Gridworld: Oracle vs DNF CE vs Half DNF vs DNF WCE (and DNF CE with the paper's
unshared labels, and DNF CE trained on the domain's axiom clauses too), tested against full
states.

```
python -m experiments.gridworld                      # the full run (generates its data)
python -m experiments.gridworld --quick              # a ~2-minute smoke test (configs/gridworld.py:quick)
python -m experiments.gridworld --config.num_epochs=8 --config.models=oracle,dnf_ce
```

Writes ``report.md``, ``f1.png`` and ``results.json`` into the workdir, one
folder per model under ``models/`` (checkpoints, metrics.jsonl, TensorBoard),
and prints the headline table. See `gp_jax.envs.gridworld.experiment`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from absl import app, flags

from gp_jax import configs, train
from gp_jax.checkpoint import CheckpointError
from gp_jax.envs.gridworld import experiment, report
from gp_jax.workdir import WorkdirError

_CONFIG = configs.define_config_flag(Path(__file__).parents[1] / "configs" / "gridworld.py")
_WORKDIR = flags.DEFINE_string("workdir", None, "default: runs/gridworld[-quick]")
_NO_PROGRESS = flags.DEFINE_bool("no-progress", False, "hide progress bars")


def main(argv: list[str]) -> int:
    config = configs.command_config(
        _CONFIG, argv, _NO_PROGRESS.value, experiment.GridworldExperiment.name
    )
    workdir = _WORKDIR.value or ("runs/gridworld-quick" if flags.FLAGS.quick else "runs/gridworld")
    try:
        summary = experiment.GridworldExperiment().run(config, workdir)
    except train.NonFiniteLossError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except (WorkdirError, CheckpointError) as e:  # a file, another run's, damaged checkpoints
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(report.format_table(summary))
    print(f"report: {workdir}/report.md, plot: {workdir}/f1.png")
    return 0


if __name__ == "__main__":
    app.run(lambda argv: sys.exit(main(argv)))
