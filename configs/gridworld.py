"""Config of ``python -m experiments.gridworld`` (paper Fig. 5: full vs partial labels).

    python -m experiments.gridworld                                  # this file, the full run
    python -m experiments.gridworld --config=configs/gridworld.py:quick   # or --quick
    python -m experiments.gridworld --config.num_epochs=8 --config.models=oracle,dnf_ce

The values (and what each means) are in `gp_jax.envs.gridworld.experiment.get_config`.
"""

from gp_jax import configs
from gp_jax.envs.gridworld import experiment


def get_config(arg: str = ""):
    """``arg``: "" (the full run) or "quick" (1,000 actions, 3 epochs)."""
    return configs.variant(experiment.get_config(), arg, experiment.quick)
