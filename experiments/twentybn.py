"""The command line shared by ``python -m experiments.20bn_wce`` and ``20bn_ce``.

```
python -m experiments.20bn_wce --data-dir DATA --workdir runs/20bn_wce \
    --config.backbone_weights=resnet50.safetensors [--config.KEY=VALUE ...]
python -m experiments.20bn_wce --data-dir DATA --workdir runs/20bn_wce --mode=predict
python -m experiments.20bn_wce --data-dir DATA --quick      # tiny smoke run, 2 epochs
```

Configs: ``configs/20bn_{wce,ce}.py``; the library: `gp_jax.envs.twentybn.experiment`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from absl import app, flags

from gp_jax import configs
from gp_jax.envs.twentybn import experiment


def main(loss: str) -> None:
    """Defines the flags of ``python -m experiments.20bn_{loss}`` and runs it."""
    config_file = Path(__file__).parents[1] / "configs" / f"20bn_{loss}.py"
    config = configs.define_config_flag(config_file)
    data_dir = flags.DEFINE_string("data-dir", None, "records of data_prep.build_shards")
    workdir = flags.DEFINE_string("workdir", f"runs/20bn_{loss}", "output folder")
    mode = flags.DEFINE_enum("mode", "train", experiment.MODES, "train, report or predict")
    no_progress = flags.DEFINE_bool("no-progress", False, "hide progress bars")
    flags.mark_flag_as_required("data-dir")

    def run(argv: list[str]) -> int:
        cfg = configs.command_config(config, argv, no_progress.value)
        return experiment.run(cfg, data_dir.value, workdir.value, mode.value)

    app.run(lambda argv: sys.exit(run(argv)))
