"""Config of ``python -m experiments.20bn_wce``: 20BN DNF WCE (class-balanced DNF cross entropy), Table I.

    python -m experiments.20bn_wce --data-dir DATA --config.backbone_weights=resnet50.safetensors
    python -m experiments.20bn_wce --data-dir DATA --quick   # = --config=configs/20bn_wce.py:quick
    python -m experiments.20bn_wce --data-dir DATA --config=configs/20bn_wce.py:original

The values (and what each means) are in `gp_jax.envs.twentybn.experiment.get_config`; "quick"
is the tiny model on small frames for 2 epochs; "original" switches every training choice to
the original code's (`experiment.original`); "original,quick" is its smoke-run size.
"""

from gp_jax import configs
from gp_jax.envs.twentybn import experiment


def get_config(arg: str = ""):
    """``arg``: "" (paper), "quick", "original", "dinov2" or "PRESET,quick" (``experiment.presets``)."""
    return configs.variant(
        experiment.get_config("wce"), arg, experiment.quick, experiment.presets()
    )
