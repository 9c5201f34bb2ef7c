"""Config of ``python -m experiments.20bn_ce``: 20BN DNF CE (DNF cross entropy), Table I.

    python -m experiments.20bn_ce --config.data_dir=DATA --config.backbone_weights=resnet50.safetensors
    python -m experiments.20bn_ce --config.data_dir=DATA --quick   # = --config=configs/20bn_ce.py:quick
    python -m experiments.20bn_ce --config.data_dir=DATA --config=configs/20bn_ce.py:original

The values (and what each means) are in `configs/twentybn.py` and `configs/records.py`;
"quick" is the tiny model on small frames for 2 epochs; "original" switches every training
choice to the original code's (`records.original`); "original,quick" is its smoke-run size.
"""

from configs import twentybn


def get_config(arg: str = ""):
    """``arg``: "" (paper), "quick", "original", "dinov2" or "PRESET,quick"."""
    return twentybn.variant("ce", arg)
