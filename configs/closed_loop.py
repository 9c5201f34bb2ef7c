"""Config of ``python -m experiments.closed_loop`` (closed vs open loop on Gridworld, predicted
vs perfect states), and the schema of that experiment kind.

    python -m experiments.closed_loop --config.checkpoint=DIR [--config.episodes=100 \
        --config.loop.fail=0.2 --config.loop.disturb=0.05 --config.seed=0] [--workdir DIR]
    python -m experiments.closed_loop --config.perceiver=true      # perfect perceiver only

Fields:
  checkpoint: a Gridworld checkpoint folder (or fit workdir); "" = the perfect perceiver only.
  perceiver: "auto" (the checkpoint's classifier, if given, and the perfect perceiver) or
    "true" (the perfect perceiver only).
  episodes, seed: how many episodes, and the seed of their starts, faults and disturbances.
  goals: goal formulas drawn per episode, separated by ";"; "" = the problem's ``:goal``.
  start: "random" (uniform over the consistent states) or "init" (the problem's :init).
  image_size: rendered image side; 0 = the checkpoint's training frame size, else 128.
  fill_static: take the static propositions from the problem's :init (the known map), not
    from the classifier (`PredictorPerceiver.fill_static`).
  project: also run the classifier snapped to the most likely consistent state
    (`ProjectedPerceiver`, rows "predictor+projection").
  progress: show a tqdm bar.
  loop: the executor's `gp_jax.closed_loop.executor.LoopConfig`, field for field: ``fail``
    (action failure probability p), ``disturb`` (disturbance probability q per step),
    ``max_steps`` (step budget per episode), ``threshold``, ``strategy`` ("bfs", "astar",
    "greedy"), ``max_nodes`` and ``time_limit`` (the planner's bounds per search),
    ``max_retries`` (closed loop: give an action up after this many futile tries in a row;
    0 = never).
"""

from __future__ import annotations

import ml_collections


def get_config(arg: str = "") -> ml_collections.ConfigDict:
    """The settings of the measured runs in BUILD.md (100 episodes, p = 0.2, q = 0.05)."""
    from gp_jax import configs

    if arg:
        raise configs.ConfigError(f"config argument {arg!r}: the closed-loop config takes none")
    config = ml_collections.ConfigDict()
    config.checkpoint = ""
    config.perceiver = "auto"
    config.episodes = 100
    config.seed = 0
    config.goals = ""
    config.start = "random"
    config.image_size = 0
    config.fill_static = True
    config.project = False
    config.progress = True
    config.loop = ml_collections.ConfigDict(
        {
            "fail": 0.2,
            "disturb": 0.05,
            "max_steps": 60,
            "threshold": 0.5,
            "strategy": "bfs",
            "max_nodes": 50_000,
            "time_limit": 5.0,
            "max_retries": 0,
        }
    )
    return config
