"""Train-step speed of PredicateNet against the original code's data flow, side by side.

    python -m benchmarks.train_step [--batch 2] [--height 240] [--width 494] [--repeats 3]

At 20BN shapes (240 x 494 frames, the 20BN domain's objects and argument combinations, ResNet-50
stride-16 frozen backbone, 2048-wide head: the ``paper`` preset), on the same inputs and the same
parameters, one jitted forward + backward step (loss: sum of softplus of the valid logits, so this
script does not depend on gp_jax.loss) of:

* ``ours``: the backbone once per image, all combinations from that one feature map, the first
  head layer computed by parts (``PredicateNet`` as shipped);
* ``ours-dense``: as ours but the first head layer on the concatenated channels;
* ``paper``: the original code's data flow: the backbone re-run for every (image, combination)
  row (``paper_dataflow=True``).

Reports examples/s (median of ``--repeats`` timed runs after one warm-up; runs are interleaved
round by round so that load from other processes hits every variant alike), FLOPs per step from
XLA's cost analysis of the compiled step, achieved FLOP/s, and the FLOP/s of a jitted float32
matmul timed in the same rounds. Timings on a shared machine are noisy.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from gp_jax import model


def twentybn_combinations() -> tuple[np.ndarray, int, int]:
    """(combos [C, M] int32, P, O) of the 20BN domain, computed from its PDDL."""
    from gp_jax.envs import twentybn
    from gp_jax.pddl import Pddl
    from gp_jax.pddl.combos import Combinations

    root = os.path.dirname(twentybn.__file__)
    pddl = Pddl.load(
        os.path.join(root, "domain.pddl"),
        os.path.join(root, "problem.pddl"),
        volatile=("visible",),
        distinct_arguments=True,
    )
    cb = Combinations.from_pddl(pddl)
    return np.asarray(cb.table, np.int32), int(cb.num_predicates), len(pddl.objects)


def make_inputs(batch: int, height: int, width: int, num_objects: int, seed: int = 0):
    """uint8 images [B, H, W, 3], boxes [B, O, 4] inside the frame, all objects present."""
    rng = np.random.default_rng(seed)
    images = rng.integers(0, 256, (batch, height, width, 3), dtype=np.uint8)
    x1 = rng.uniform(0, width * 0.6, (batch, num_objects))
    y1 = rng.uniform(0, height * 0.6, (batch, num_objects))
    x2 = np.minimum(x1 + rng.uniform(20, width * 0.4, x1.shape), width)
    y2 = np.minimum(y1 + rng.uniform(20, height * 0.4, y1.shape), height)
    boxes = np.stack([x1, y1, x2, y2], -1).astype(np.float32)
    present = np.ones((batch, num_objects), bool)
    return jnp.asarray(images), jnp.asarray(boxes), jnp.asarray(present)


def make_step(net: model.PredicateNet) -> Callable:
    """Jitted (params, batch_stats, images uint8, boxes, present, combos) -> (loss, grads, stats)."""

    def loss_fn(params, batch_stats, images, boxes, present, combos):
        (logits, valid), updates = net.apply(
            {"params": params, "batch_stats": batch_stats},
            model.normalize_images(images),
            boxes,
            present,
            combos,
            train=True,
            mutable=["batch_stats"],
        )
        loss = jnp.sum(jax.nn.softplus(logits) * valid[..., None])
        return loss, updates["batch_stats"]

    def step(params, batch_stats, images, boxes, present, combos):
        (loss, stats), grads = jax.value_and_grad(loss_fn, has_aux=True)(
            params, batch_stats, images, boxes, present, combos
        )
        return loss, grads, stats

    return jax.jit(step)


def flops_of(compiled: Any) -> float:
    cost = compiled.cost_analysis()
    if isinstance(cost, Sequence):  # older jax: one dict per device
        cost = cost[0]
    return float(cost.get("flops", float("nan")))


def main(argv: Sequence[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch", type=int, default=2)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=494)
    parser.add_argument("--preset", default="paper", choices=model.predicate_net.PRESETS)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--matmul", type=int, default=2048, help="side of the reference matmul")
    parser.add_argument(
        "--variants", default="ours,ours-dense,paper", help="comma list of ours,ours-dense,paper"
    )
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    args = parser.parse_args(argv)

    combos, num_predicates, num_objects = twentybn_combinations()
    cfg = model.model_config(args.preset)
    images, boxes, present = make_inputs(args.batch, args.height, args.width, num_objects)
    combos = jnp.asarray(combos)
    print(
        f"jax {jax.__version__} on {jax.devices()[0].platform} ({os.cpu_count()} CPUs visible); "
        f"preset {args.preset}: {cfg.backbone.arch} stages 1..{cfg.backbone.num_stages} "
        f"frozen={cfg.backbone.frozen}, head {cfg.head_width}; batch {args.batch} x "
        f"{args.height}x{args.width}, O={num_objects}, C={combos.shape[0]}, M={combos.shape[1]}, "
        f"P={num_predicates}"
    )

    variants = {
        "ours": {},
        "ours-dense": {"factorized_head_input": False},
        "paper": {"paper_dataflow": True},
    }
    chosen = [v.strip() for v in args.variants.split(",") if v.strip()]
    for name in chosen:
        if name not in variants:
            parser.error(f"unknown variant {name!r}; expected some of {sorted(variants)}")

    net = model.build_model(cfg, num_predicates)
    start = time.perf_counter()
    variables = jax.jit(net.init)(
        jax.random.key(0, impl="rbg"), model.normalize_images(images), boxes, present, combos
    )
    jax.block_until_ready(variables)
    print(
        f"init {time.perf_counter() - start:.1f} s, {model.count_params(variables['params'])} params"
    )

    # Compile and warm up everything first, then time in rounds (each round runs every variant
    # and the matmul once) so that load from other processes hits all of them alike.
    batch = (variables["params"], variables["batch_stats"], images, boxes, present, combos)
    runs: dict[str, Callable[[], Any]] = {}
    flops: dict[str, float] = {}
    for name in chosen:
        step = make_step(model.build_model(cfg, num_predicates, **variants[name]))
        start = time.perf_counter()
        compiled = step.lower(*batch).compile()
        flops[name] = flops_of(compiled)
        runs[name] = lambda c=compiled: c(*batch)
        jax.block_until_ready(runs[name]())
        print(f"{name:>10}: compiled and warmed up in {time.perf_counter() - start:.0f} s")
    n = args.matmul
    key = jax.random.key(0)
    a = jax.random.normal(key, (n, n), jnp.float32)
    b = jax.random.normal(jax.random.fold_in(key, 1), (n, n), jnp.float32)
    matmul = jax.jit(jnp.matmul).lower(a, b).compile()
    runs["matmul"] = lambda: matmul(a, b)
    jax.block_until_ready(runs["matmul"]())
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(args.repeats):
        for name, fn in runs.items():
            for _ in range(3 if name == "matmul" else 1):
                start = time.perf_counter()
                jax.block_until_ready(fn())
                times[name].append(time.perf_counter() - start)
    rate = 2.0 * n**3 / statistics.median(times["matmul"])
    print(f"float32 matmul {n}^3: {rate / 1e9:.1f} GFLOP/s (median of {len(times['matmul'])})")
    results: dict[str, dict[str, Any]] = {}
    for name in chosen:
        t = statistics.median(times[name])
        results[name] = {
            "seconds": t,
            "times": times[name],
            "examples_per_s": args.batch / t,
            "flops": flops[name],
            "flops_per_s": flops[name] / t,
        }
        print(
            f"{name:>10}: {t:7.3f} s/step (runs {', '.join(f'{x:.2f}' for x in times[name])}), "
            f"{args.batch / t:6.3f} examples/s, {flops[name] / 1e9:8.1f} GFLOP/step, "
            f"{flops[name] / t / 1e9:6.1f} GFLOP/s"
        )
    for name, r in results.items():
        print(f"{name:>10}: achieved {r['flops_per_s'] / rate:6.1%} of the matmul rate")
    if "ours" in results:
        for other in ("ours-dense", "paper"):
            if other in results:
                speed = results["ours"]["examples_per_s"] / results[other]["examples_per_s"]
                fl = results[other]["flops"] / results["ours"]["flops"]
                print(f"ours vs {other}: {speed:.2f}x examples/s, {fl:.2f}x fewer FLOPs per step")
    summary = {
        "config": vars(args),
        "matmul_flops_per_s": rate,
        "results": results,
    }
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)
    return summary


if __name__ == "__main__":
    main()
