"""Loop speed: time per perceive + plan step of the Gridworld closed loop on this machine.

    python -m benchmarks.closed_loop [--checkpoint DIR] [--random-model gridworld] [--episodes 20]

Runs closed-loop episodes (p = 0.2 failures, q = 0.05 disturbances, problem goal) with
the perfect perceiver and, when given, the classifier of a checkpoint
(``--checkpoint``) or a random-weight model (``--random-model gridworld``: the
model ``experiments.gridworld`` trains, or a preset ``tiny``/``cpu``/``paper``: the
same compute as a trained model, for timing only). Prints the median
perceive, plan and total time per step, the loop rate in Hz (target >= 10 Hz for the
Gridworld model) and the ratio to the perfect perceiver; each classifier twice: with
the network run on only the argument combinations read from the image (what the loop
uses) and on all the combinations of its layout (33 for Gridworld). The first perception
(jit compile) is a warm-up and not timed.
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from gp_jax.closed_loop import (
    Executor,
    GridworldWorld,
    LoopConfig,
    PredictorPerceiver,
    TruePerceiver,
    run_episodes,
    sample_episodes,
)
from gp_jax.envs.gridworld import load_pddl
from gp_jax.envs.gridworld.dataset import IMAGE_SIZE
from gp_jax.pddl.planner import Planner


def random_predictor(pddl, preset: str, seed: int = 0):
    """A `Predictor` with random weights (eval_shape, no init run) of a model preset
    (``tiny``, ``cpu``, ``paper``) or ``gridworld``, the model of ``experiments.gridworld``."""
    import jax

    from configs import base, gridworld
    from gp_jax import train
    from gp_jax.envs.gridworld import experiment
    from gp_jax.infer import Predictor

    # Only the combinations some proposition uses (33 of 585), like experiments.gridworld.
    layout = experiment.selected_layout(pddl)
    # "gridworld": the model experiments.gridworld trains
    config = gridworld.get_config() if preset == "gridworld" else base.get_config(preset)
    net = train.build_net(config, layout)
    o = len(layout.objects)
    abstract = jax.eval_shape(
        lambda: net.init(
            jax.random.PRNGKey(0),
            np.zeros((1, 32, 32, 3), np.float32),
            np.zeros((1, o, 4), np.float32),
            np.ones((1, o), bool),
            np.asarray(layout.table),
            train=False,
        )
    )
    rng = np.random.default_rng(seed)

    def fill(path, leaf):
        name = jax.tree_util.keystr(path)
        if "var" in name or "scale" in name:
            return np.ones(leaf.shape, leaf.dtype)
        if "bias" in name or "mean" in name or leaf.ndim < 2:
            return np.zeros(leaf.shape, leaf.dtype)
        # He-scaled kernels keep activations at unit scale: tiny random weights make
        # subnormal floats, which run many times slower on CPUs and skew the timing.
        fan_in = int(np.prod(leaf.shape[:-1]))
        return (np.sqrt(2.0 / fan_in) * rng.standard_normal(leaf.shape)).astype(leaf.dtype)

    return Predictor(net, jax.tree_util.tree_map_with_path(fill, abstract), layout)


def time_perceiver(executor, specs, perceiver, seed: int) -> dict[str, float]:
    perceiver.perceive(specs[0].start)  # warm-up: compile
    results = run_episodes(executor, specs, [perceiver], seed, modes=("closed",))
    recs = [r for ep in results[("closed", perceiver.name)] for r in ep.records]
    perceive = [r.seconds_perceive for r in recs]
    plan = [r.seconds_plan for r in recs]
    total = [a + b for a, b in zip(perceive, plan, strict=True)]
    return {
        "steps": len(recs),
        "perceive_ms": 1e3 * statistics.median(perceive),
        "plan_ms": 1e3 * statistics.median(plan),
        "total_ms": 1e3 * statistics.median(total),
        "p90_ms": 1e3 * float(np.percentile(total, 90)),
        "hz": 1.0 / statistics.median(total),
        "success": float(np.mean([ep.success for ep in results[("closed", perceiver.name)]])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.closed_loop")
    parser.add_argument("--checkpoint", default=None, help="a Gridworld checkpoint folder")
    parser.add_argument(
        "--random-model",
        default=None,
        help="time a random-weight model: gridworld (experiments.gridworld's), tiny, cpu, paper",
    )
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument(
        "--image-size",
        type=int,
        default=None,
        help="rendered image side; default the checkpoint's, 64 (experiments.gridworld) else",
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    pddl = load_pddl()
    planner = Planner(pddl)
    world = GridworldWorld(pddl, args.image_size or IMAGE_SIZE)
    executor = Executor(planner, LoopConfig(fail=0.2, disturb=0.05, max_steps=30), world)
    specs, _ = sample_episodes(planner, world.sample_state, args.episodes, args.seed)
    rows = [("perfect", time_perceiver(executor, specs, TruePerceiver(pddl), args.seed))]
    models = []  # (name, predictor, world)
    if args.checkpoint:
        from gp_jax.closed_loop.experiment import load_predictor_perceiver

        perceiver, pworld = load_predictor_perceiver(args.checkpoint, pddl, args.image_size)
        models.append((f"checkpoint ({pworld.image_size} px)", perceiver.predictor, pworld))
    if args.random_model:
        predictor = random_predictor(pddl, args.random_model, args.seed)
        models.append((f"random {args.random_model} ({world.image_size} px)", predictor, world))
    for name, predictor, pworld in models:
        pexec = Executor(planner, executor.config, pworld)
        for reduced in (True, False):
            perceiver = PredictorPerceiver(
                predictor, pddl, pworld.render, static=pworld.fixed, reduced=reduced
            )
            label = f"{name}{'' if reduced else ', all layout combinations'}"
            rows.append((label, time_perceiver(pexec, specs, perceiver, 0)))
    base = rows[0][1]["total_ms"]
    print(f"Gridworld closed loop, {args.episodes} episodes (p = 0.2, q = 0.05)")
    if args.checkpoint:
        print(f"checkpoint: {args.checkpoint}")
    print(
        f"{'perceiver':<50} {'steps':>5} {'perceive ms':>11} {'plan ms':>8} {'step ms':>8} "
        f"{'p90 ms':>7} {'Hz':>8} {'x perfect':>9} {'success':>7}"
    )
    for name, r in rows:
        print(
            f"{name:<50} {r['steps']:>5} {r['perceive_ms']:>11.3f} {r['plan_ms']:>8.3f} "
            f"{r['total_ms']:>8.3f} {r['p90_ms']:>7.2f} {r['hz']:>8.1f} "
            f"{r['total_ms'] / base:>9.1f} {r['success']:>7.0%}"
        )
    if len(rows) > 1:
        worst = min(r["hz"] for name, r in rows[1:] if "all layout" not in name)
        print(f"target >= 10 Hz for the Gridworld model: {'met' if worst >= 10 else 'NOT met'}")


if __name__ == "__main__":
    main()
