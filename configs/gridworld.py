"""Config of ``python -m experiments.gridworld`` (paper Fig. 5: full vs partial labels), and
the schema of that experiment kind.

    python -m experiments.gridworld                                  # this file, the full run
    python -m experiments.gridworld --config=configs/gridworld.py:quick   # or --quick
    python -m experiments.gridworld --config.num_epochs=8 --config.models=oracle,dnf_ce

The default (full) experiment: 10,000 training and 10,000 test actions, seed 0. The model is
the ``cpu`` preset of `gp_jax.model`, cut down further so that the five models train in well
under an hour on two CPU cores: a 16-wide ResNet-18 to layer 2 (stride 8, one block per
stage) on 64 x 64 frames, trained from scratch, RoIAlign 4 x 4, one 32-wide bottleneck block
in the head.

Fields beyond :mod:`configs.base`:
  models: comma-separated, some of `gp_jax.envs.gridworld.experiment.MODELS`
    (those of `gp_jax.envs.gridworld.report.MODEL_TITLES`).
  data_dir: the generated records' folder; "" = ``WORKDIR/data-TRAIN-TEST-SIZEpx-seedSEED``.
  generate.train, generate.test, generate.seed: the actions the data is sampled from (the
    ``train_extra`` split of Half DNF has ``generate.train`` more).
  generate.val: the validation actions, sampled like test on their own stream, that each
    model's calibration is fitted on (0: none, the checkpoints stay uncalibrated).
  curve_examples: test examples evaluated after every epoch (the F1 curve).
  calibration: what each model's probabilities are calibrated by, fitted per predicate on
    the val split (`gp_jax.envs.gridworld.decoded.CALIBRATIONS`): "none", "temperature" or
    "platt" (a temperature and a bias).
  calibration_fit: what it is fitted against on the val split
    (`gp_jax.envs.gridworld.decoded.CALIBRATION_FITS`): "state", the full states of its
    changeable propositions, or "labels", the entries the model's own kind of labels decides.
  dnf_ce_constraint_weight: the constraint loss's weight in the ``dnf_ce_constraint`` model
    (``constraint_weight``, 0 by default, is every other model's).
  input.height = input.width: the side of the square renderings.
  data.eval_batch_size: the evaluation batches (curve and test).
"""

from __future__ import annotations

import ml_collections

from configs import base
from gp_jax.envs.gridworld.dataset import IMAGE_SIZE
from gp_jax.envs.gridworld.report import MODEL_TITLES


def full() -> ml_collections.ConfigDict:
    """The full run's values."""
    config = base.get_config("cpu")
    config.expect_pretrained = False  # by design: the renderings are not natural images
    m = config.model
    m.backbone.width = 16
    m.backbone.blocks = (1, 1)
    m.backbone.num_stages = 2
    m.roi_size = 4
    m.box_channels = 8
    m.head_width = 32
    m.head_blocks = 1
    config.num_epochs = 5  # test F1 levels off after 2-3 epochs (measured at 10,000 actions)
    config.batch_size = 32
    config.learning_rate = 1e-3  # from scratch (the paper's 1e-4 fine-tunes ImageNet weights)
    config.lr_decay_epochs = 2
    config.eval_target = "state"  # tested against the full states
    config.log_every_steps = 50
    config.checkpoint_max_to_keep = 2
    config.models = ",".join(MODEL_TITLES)
    config.input = base.input_config(IMAGE_SIZE, IMAGE_SIZE)  # square renderings of this side
    config.data_dir = ""
    config.generate = ml_collections.ConfigDict(
        {"train": 10000, "test": 10000, "val": 2000, "seed": 0}
    )
    config.curve_examples = 2000
    config.dnf_ce_constraint_weight = 0.1
    config.calibration = "platt"
    config.calibration_fit = "state"
    config.data = base.data_config(eval_batch_size=64)
    return config


def quick(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """The ``--quick`` smoke-test version: 1,000 actions, 3 epochs (1.8 min on two idle cores)."""
    config = ml_collections.ConfigDict(config.to_dict())
    config.generate.train = 1000
    config.generate.test = 256
    config.generate.val = 256
    config.num_epochs = 3
    config.curve_examples = 256
    config.log_every_steps = 8
    return config


def get_config(arg: str = "") -> ml_collections.ConfigDict:
    """``arg``: "" (the full run) or "quick" (1,000 actions, 3 epochs)."""
    from gp_jax import configs

    return configs.variant(full(), arg, quick)
