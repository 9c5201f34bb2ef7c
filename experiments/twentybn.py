"""The command line shared by ``python -m experiments.20bn_wce`` and ``20bn_ce``.

```
python -m experiments.20bn_wce --config.data_dir=DATA --workdir runs/20bn_wce \
    --config.backbone_weights=resnet50.safetensors [--config.KEY=VALUE ...]
python -m experiments.20bn_wce --config.data_dir=DATA --workdir runs/20bn_wce --mode=predict
python -m experiments.20bn_wce --config.data_dir=DATA --quick      # tiny smoke run, 2 epochs
```

``--data-dir DIR`` (the spelling before this release) still works, with a warning.
Configs: ``configs/20bn_{wce,ce}.py``; the library: `gp_jax.envs.twentybn.experiment`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from absl import app, flags

from gp_jax import configs
from gp_jax import experiment as records_experiment
from gp_jax.envs.twentybn import experiment


def main(loss: str) -> None:
    """Defines the flags of ``python -m experiments.20bn_{loss}`` and runs it."""
    config_file = Path(__file__).parents[1] / "configs" / f"20bn_{loss}.py"
    config = configs.define_config_flag(config_file)
    workdir = flags.DEFINE_string("workdir", f"runs/20bn_{loss}", "output folder")
    modes = tuple(experiment.TwentyBnExperiment.modes)
    mode = flags.DEFINE_enum("mode", None, modes, "shorthand for --config.mode")
    no_progress = flags.DEFINE_bool("no-progress", False, "hide progress bars")

    def run(argv: list[str]) -> int:
        cfg = configs.command_config(
            config, argv, no_progress.value, experiment.TwentyBnExperiment.name, ("data_dir",)
        )
        if mode.value:
            cfg.mode = mode.value
        return records_experiment.main(experiment.TwentyBnExperiment(), cfg, workdir.value)

    app.run(lambda argv: sys.exit(run(argv)))
