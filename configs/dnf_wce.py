"""Config of ``python -m experiments.train``: DNF WCE (class-balanced DNF cross entropy) on any records.

    python -m experiments.train --config=configs/dnf_wce.py --config.data_dir=DATA --workdir runs/mine
    python -m experiments.train --config=configs/dnf_wce.py:quick --config.data_dir=DATA   # tiny, CPU

The records carry their domain (propositions, objects, layout). The values (and what each
means) are in `configs/records.py`; "quick" is the tiny model on 96 x 128 frames;
"original" switches every training choice to the original code's (`records.original`), "dinov2"
puts a frozen DINOv2 ViT-S/14 under the heads (`records.dinov2`).
"""

from configs import records


def get_config(arg: str = ""):
    """``arg``: "" (paper), "quick", "original", "dinov2" or "PRESET,quick"."""
    return records.variant("wce", arg)
