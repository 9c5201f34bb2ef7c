"""Config of ``python -m experiments.20bn_ce``: 20BN DNF CE (DNF cross entropy), Table I.

    python -m experiments.20bn_ce --data-dir DATA --config.backbone_weights=resnet50.safetensors
    python -m experiments.20bn_ce --data-dir DATA --quick   # = --config=configs/20bn_ce.py:quick

The values (and what each means) are in `gp_jax.envs.twentybn.experiment.get_config`; "quick"
is the tiny model on small frames for 2 epochs.
"""

from gp_jax import configs
from gp_jax.envs.twentybn import experiment


def get_config(arg: str = ""):
    return configs.variant(experiment.get_config("ce"), arg, experiment.quick)
