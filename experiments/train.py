"""Train DNF CE or DNF WCE on the records of any domain; write Table I, plots, checkpoints.

```
python -m experiments.train --config=configs/dnf_wce.py --config.data_dir=DATA \
    --workdir runs/mine [--config.KEY=VALUE ...]
python -m experiments.train --config=configs/dnf_ce.py:quick --config.data_dir=DATA   # tiny
python -m experiments.train --config=configs/dnf_wce.py --config.data_dir=DATA \
    --workdir runs/mine --mode=report       # the test report of the latest checkpoint
python -m gp_jax.infer --checkpoint runs/mine --image frame.jpg --boxes boxes.json
```

The library: `gp_jax.experiment` (`RecordsExperiment`); the values: `configs/records.py`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from absl import app, flags

from gp_jax import configs, experiment

_CONFIG = configs.define_config_flag(Path(__file__).parents[1] / "configs" / "dnf_wce.py")
_WORKDIR = flags.DEFINE_string("workdir", "runs/train", "output folder")
_MODE = flags.DEFINE_enum("mode", None, ("train", "report"), "shorthand for --config.mode")
_NO_PROGRESS = flags.DEFINE_bool("no-progress", False, "hide progress bars")


def main(argv: list[str]) -> int:
    cfg = configs.command_config(
        _CONFIG, argv, _NO_PROGRESS.value, experiment.RecordsExperiment.name, ("data_dir",)
    )
    if _MODE.value:
        cfg.mode = _MODE.value
    return experiment.main(experiment.RecordsExperiment(), cfg, _WORKDIR.value)


if __name__ == "__main__":
    app.run(lambda argv: sys.exit(main(argv)))
