"""The Gridworld closed-loop experiment: closed vs open loop, predicted vs perfect perception.

`ClosedLoopExperiment().run(config, workdir)` (:func:`run_experiment`; the config is
``configs/closed_loop.py``) samples the episode starts, runs every episode in
closed and open loop with each perceiver (the checkpoint's `PredictorPerceiver` when
a checkpoint is given, and always the perfect `TruePerceiver` as the upper bound),
and writes ``report.md``, ``episode.png`` and ``episodes.jsonl`` (one line per episode:
its figures, actions tried and failed, and per perception the wrongly predicted
propositions) into ``workdir``. ``python -m experiments.closed_loop`` is its shell.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any

import ml_collections
import numpy as np

from gp_jax import configs
from gp_jax import workdir as workdir_lib
from gp_jax.closed_loop.executor import (
    MODES,
    Episode,
    Executor,
    LoopConfig,
    StepRecord,
    run_episodes,
    sample_episodes,
    summarize,
)
from gp_jax.closed_loop.gridworld import RENDER_SIZE, GridworldWorld
from gp_jax.closed_loop.perceive import (
    Perceiver,
    PredictorPerceiver,
    ProjectedPerceiver,
    TruePerceiver,
)
from gp_jax.closed_loop.report import (
    choose_episode,
    episode_strip,
    errors_table,
    format_report,
)
from gp_jax.experiment import Experiment
from gp_jax.pddl import Pddl, PddlError
from gp_jax.pddl.planner import Planner


def loop_config(config: ml_collections.ConfigDict) -> LoopConfig:
    """The executor's settings: ``config.loop`` as they are (``max_retries`` 0: never)."""
    loop = config.loop.to_dict()
    loop["max_retries"] = int(loop["max_retries"]) or None
    return LoopConfig(**loop)


def goals_of(config: ml_collections.ConfigDict) -> tuple[str, ...]:
    """``config.goals``: the ";"-separated goal formulas (empty: the problem's :goal)."""
    return tuple(g.strip() for g in str(config.goals).split(";") if g.strip())


class ExperimentError(ValueError):
    """A checkpoint that is missing or not a Gridworld classifier, or a bad goal."""


def load_predictor_perceiver(
    checkpoint: str, pddl: Pddl, image_size: int | None = None, fill_static: bool = True
) -> tuple[PredictorPerceiver, GridworldWorld]:
    """Restores a checkpoint and wraps it with a world rendering at its image size.

    Raises ExperimentError naming the checkpoint and the reason when it is missing,
    unreadable or not a Gridworld classifier.
    """
    from gp_jax import checkpoint as ckpt_lib
    from gp_jax.infer import Predictor

    if not os.path.isdir(checkpoint):
        why = "not a folder" if os.path.exists(checkpoint) else "no such folder"
        raise ExperimentError(f"--checkpoint {checkpoint}: {why}")
    try:
        predictor = Predictor.restore(checkpoint)
    except (ckpt_lib.CheckpointError, ValueError, KeyError) as e:
        raise ExperimentError(
            f"--checkpoint {checkpoint}: not a usable gp_jax checkpoint ({e})"
        ) from None
    env = predictor.metadata.get("env")
    if env not in (None, "gridworld"):
        raise ExperimentError(
            f"--checkpoint {checkpoint}: a classifier of the '{env}' environment, not Gridworld"
        )
    trained = (predictor.input_size or {}).get("height")  # the training frames' side
    size = image_size or int(trained or RENDER_SIZE)
    world = GridworldWorld(pddl, size)
    try:
        perceiver = PredictorPerceiver(
            predictor, pddl, world.render, fill_static, static=world.fixed
        )
    except ValueError as e:
        raise ExperimentError(f"--checkpoint {checkpoint}: {e}") from None
    missing = [p for p in perceiver.unpredicted if not world.fixed[pddl.index(p)]]
    if missing:
        raise ExperimentError(
            f"--checkpoint {checkpoint}: the classifier does not predict the Gridworld "
            f"propositions {missing[:5]}{' ...' if len(missing) > 5 else ''}: not a "
            "Gridworld checkpoint?"
        )
    return perceiver, world


def run_experiment(
    config: ml_collections.ConfigDict, workdir: str | os.PathLike[str]
) -> dict[str, Any]:
    """Runs the experiment (``configs/closed_loop.py``) and writes its report; returns
    summaries and file paths."""
    from gp_jax.envs.gridworld import load_pddl

    configs.validate(config, ClosedLoopExperiment.name)
    checkpoint = str(config.checkpoint) if config.perceiver == "auto" else ""
    image_size = int(config.image_size) or None
    goals = goals_of(config)
    loop = loop_config(config)
    workdir = os.fspath(workdir)
    pddl = load_pddl()
    planner = Planner(pddl)
    perceivers: list[Perceiver] = []
    notes: list[str] = []
    world = GridworldWorld(pddl, image_size or RENDER_SIZE)
    if checkpoint:
        predicted, world = load_predictor_perceiver(
            checkpoint, pddl, image_size, config.fill_static
        )
        perceivers.append(predicted)
        if config.project:
            perceivers.append(ProjectedPerceiver(predicted, pddl, world.fixed))
    else:
        notes.append(
            "No checkpoint given: only the perfect (true-state) perceiver was run; "
            "pass --checkpoint DIR for the trained classifier."
        )
    perceivers.append(TruePerceiver(pddl))
    executor = Executor(planner, loop, disturber=world)
    for goal in goals:
        try:
            planner.goal_terms(goal)
        except PddlError as e:
            raise ExperimentError(f"--goal {goal!r}: {e}") from None
    sample_state = world.sample_state if config.start == "random" else _initial(pddl)
    specs, skipped = sample_episodes(
        planner, sample_state, int(config.episodes), config.seed, goals or None
    )
    bar = None
    if config.progress:
        from tqdm import tqdm

        bar = tqdm(total=len(specs) * len(perceivers) * len(MODES), desc="episodes")
    results = run_episodes(
        executor, specs, perceivers, config.seed, progress=(bar.update if bar else None)
    )
    if bar is not None:
        bar.close()

    os.makedirs(workdir, exist_ok=True)
    shown = choose_episode(results[("closed", perceivers[0].name)])
    figure = episode_strip(
        shown,
        planner,
        world.render,
        os.path.join(workdir, "episode.png"),
        loop.threshold,
        hidden=world.fixed,
    )
    settings = {
        "episodes": len(specs),
        "action failure probability p": loop.fail,
        "disturbance probability q per step": loop.disturb,
        "seed": config.seed,
        "step budget": loop.max_steps,
        "goals": ", ".join(sorted({s.goal for s in specs})),
        "starts": (
            "uniform over the consistent Gridworld states"
            if config.start == "random"
            else "the problem's :init"
        )
        + f" (skipped {skipped.trivial} whose goal already held, {skipped.unreachable} "
        "with the goal unreachable)",
        "mean shortest plan from the true start": (
            f"{sum(s.optimal for s in specs) / len(specs):.2f}"
        ),
        "planner": f"{loop.strategy}, threshold {loop.threshold}",
        "give up an action after": (
            f"{loop.max_retries} futile tries in a row (closed loop)"
            if loop.max_retries
            else "never (retries forever)"
        ),
        "checkpoint": checkpoint or "none",
        "static propositions": (
            "from the problem's :init (the known map)"
            if config.fill_static and checkpoint
            else ("perceived" if checkpoint else "exact (perfect perceiver)")
        ),
        "episode.png": f"episode {shown.index}, {shown.mode} loop, {shown.perceiver} perceiver",
    }
    report = format_report(
        results,
        settings,
        notes,
        figure=os.path.basename(figure),
        errors=errors_table(results, pddl, loop.threshold),
    )
    report_path = os.path.join(workdir, "report.md")
    with open(report_path, "w", encoding="utf-8") as f:
        f.write(report)
    episodes_path = os.path.join(workdir, "episodes.jsonl")
    with open(episodes_path, "w", encoding="utf-8") as f:
        for eps in results.values():
            for ep in eps:
                f.write(json.dumps(_episode_json(ep, pddl, loop.threshold)) + "\n")
    return {
        "report": report_path,
        "figure": figure,
        "episodes": episodes_path,
        "summaries": {f"{m}/{p}": dict(summarize(eps)) for (m, p), eps in results.items()},
        "skipped": dataclasses.asdict(skipped),
    }


class ClosedLoopExperiment(Experiment):
    """``python -m experiments.closed_loop`` (schema ``configs/closed_loop.py``):
    :func:`run_experiment`."""

    name = "closed_loop"

    def run(self, config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> dict[str, Any]:
        configs.validate(config, self.name)  # before the lock makes the workdir
        with workdir_lib.lock(workdir):  # before the episodes: a bad workdir costs nothing
            return run_experiment(config, workdir)


def _initial(pddl: Pddl):
    init = pddl.initial_state

    def sample(rng: np.random.Generator) -> np.ndarray:
        return init.copy()

    return sample


def _episode_json(ep: Episode, pddl: Pddl, threshold: float) -> dict[str, Any]:
    def wrong(r: StepRecord) -> dict[str, list[str]]:
        believed = np.nan_to_num(r.probs, nan=0.0) >= threshold
        return {
            "false_positives": [pddl.propositions[i] for i in np.flatnonzero(believed & ~r.state)],
            "false_negatives": [pddl.propositions[i] for i in np.flatnonzero(~believed & r.state)],
        }

    return {
        "index": ep.index,
        "mode": ep.mode,
        "perceiver": ep.perceiver,
        "goal": ep.goal,
        "success": ep.success,
        "reason": ep.reason,
        "steps": ep.steps,
        "replans": ep.replans,
        "failed": ep.failed,
        "faults": ep.faults,
        "inapplicable": ep.inapplicable,
        "disturbances": ep.disturbances,
        "perception_errors": ep.perception_errors,
        "wrong_propositions": [wrong(r) for r in ep.records if r.probs is not None],
        "actions": [r.action for r in ep.records if r.action is not None],
        "failed_actions": [r.action for r in ep.records if r.failed],
    }
