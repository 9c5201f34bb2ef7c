"""Train-step speed of PredicateNet against the original code's data flow, side by side.

    python -m benchmarks.train_step [--batch 2 ...] [--dtype float32,bfloat16] [--height 240]
        [--width 494] [--repeats 3] [--workers 0] [--backbone dinov2_vits14]

At 20BN shapes (240 x 494 frames, the 20BN domain's objects and argument combinations, ResNet-50
stride-16 frozen backbone, 2048-wide head: the ``paper`` preset), on the same inputs and the same
parameters, one jitted forward + backward step (loss: sum of softplus of the valid logits, so this
script does not depend on gp_jax.loss) of:

* ``ours``: the backbone once per image, all combinations from that one feature map, the first
  head layer computed by parts (``PredicateNet`` as shipped);
* ``ours-dense``: as ours but the first head layer on the concatenated channels;
* ``paper``: the original code's data flow: the backbone re-run for every (image, combination)
  row (``paper_dataflow=True``).

``--backbone dinov2_vits14`` (or ``dinov2_vitb14``, a comma list) times the preset's network
with that frozen DINOv2 backbone beside the preset's own ResNet, in the same rounds.

For every batch size (``--batch 16 32``: the paper's DNF CE and DNF WCE runs) and compute dtype
(``--dtype float32,bfloat16``, ``config.dtype``) it reports examples/s (median of ``--repeats``
timed runs after one warm-up; runs are interleaved round by round so that load from other
processes hits every variant alike), FLOPs per step from XLA's cost analysis of the compiled
step, achieved FLOP/s against the rate of a jitted matmul of the same dtype timed in the same
rounds, compile seconds, the step's device footprint (XLA's memory analysis: arguments,
outputs, temporaries), the peak device memory the backend reports (GPU), and the input
pipeline's examples/s (grain, JPEG decode + resize + pad, ``--workers`` processes) on records of
the same frame size: above the step's rate, the device is fed. Timings on a shared machine are
noisy.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import device as device_lib
from gp_jax import model


def twentybn_combinations() -> tuple[np.ndarray, int, int]:
    """(combos [C, M] int32, P, O) of the 20BN domain, computed from its PDDL."""
    from gp_jax.envs import twentybn
    from gp_jax.pddl.combos import Layout

    layout = Layout.from_pddl(twentybn.load_pddl())
    return np.asarray(layout.table, np.int32), layout.num_predicates, len(layout.objects)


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


def main(argv: Sequence[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch", type=int, nargs="+", default=[2], help="batch sizes, e.g. 16 32")
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--width", type=int, default=494)
    parser.add_argument("--preset", default="paper", choices=model.predicate_net.PRESETS)
    parser.add_argument(
        "--dtype", default="float32", help="comma list of compute dtypes: float32,bfloat16"
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--matmul", type=int, default=2048, help="side of the reference matmul")
    parser.add_argument(
        "--variants", default="ours,ours-dense,paper", help="comma list of ours,ours-dense,paper"
    )
    parser.add_argument(
        "--workers", type=int, default=0, help="input pipeline processes (0: this process)"
    )
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    parser.add_argument(
        "--backbone", default="", help="comma list of DINOv2 archs to time beside the ResNet"
    )
    args = parser.parse_args(argv)

    combos, num_predicates, num_objects = twentybn_combinations()
    cfg = model.model_config(args.preset)
    combos = jnp.asarray(combos)
    device = jax.devices()[0]
    print(
        f"jax {jax.__version__} on {device.platform} ({device.device_kind}; {os.cpu_count()} "
        f"CPUs visible); preset {args.preset}: {cfg.backbone.arch} stages "
        f"1..{cfg.backbone.num_stages} frozen={cfg.backbone.frozen}, head {cfg.head_width}; "
        f"batch {args.batch} x {args.height}x{args.width}, O={num_objects}, "
        f"C={combos.shape[0]}, M={combos.shape[1]}, P={num_predicates}"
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
    dtypes = [d.strip() for d in args.dtype.split(",") if d.strip()]
    for d in dtypes:
        if d not in model.DTYPES:
            parser.error(f"--dtype: unknown {d!r}; expected some of {model.DTYPES}")

    cfgs = {cfg.backbone.arch: cfg}
    for arch in (a.strip() for a in args.backbone.split(",") if a.strip()):
        if not model.dinov2.is_dinov2(arch):
            parser.error(f"--backbone: expected DINOv2 archs {sorted(model.dinov2.ARCHS)}")
        cfgs[arch] = model.dinov2_model_config(cfg, arch)
    images, boxes, present = make_inputs(1, args.height, args.width, num_objects)
    all_variables = {}
    for arch, c in cfgs.items():
        net = model.build_model(c, num_predicates)
        start = time.perf_counter()
        all_variables[arch] = jax.jit(net.init)(
            jax.random.key(0, impl="rbg"), model.normalize_images(images), boxes, present, combos
        )
        jax.block_until_ready(all_variables[arch])
        print(
            f"{arch}: init {time.perf_counter() - start:.1f} s, "
            f"{model.count_params(all_variables[arch]['params'])} params"
        )
    multi = len(cfgs) > 1

    matmul_rate: dict[str, float] = {}
    results: dict[str, dict[str, Any]] = {}
    for b in args.batch:
        images, boxes, present = make_inputs(b, args.height, args.width, num_objects)
        # Compile and warm up everything first, then time in rounds (each round runs every
        # variant and the matmuls once) so that load from other processes hits all alike.
        runs: dict[str, Callable[[], Any]] = {}
        info: dict[str, dict[str, Any]] = {}
        for dtype, (arch, c), name in itertools.product(dtypes, cfgs.items(), chosen):
            v = all_variables[arch]
            batch = (v["params"], v.get("batch_stats", {}), images, boxes, present, combos)
            key = f"{arch}:{name}/{dtype}/b{b}" if multi else f"{name}/{dtype}/b{b}"
            net = model.build_model(
                c, num_predicates, dtype=model.compute_dtype(dtype), **variants[name]
            )
            start = time.perf_counter()
            compiled = make_step(net).lower(*batch).compile()
            runs[key] = lambda c=compiled, a=batch: c(*a)
            jax.block_until_ready(runs[key]())
            info[key] = {
                "backbone": arch,
                "variant": name,
                "dtype": dtype,
                "batch": b,
                "compile_seconds": time.perf_counter() - start,
                "flops": device_lib.flops_of(compiled),
                "compiled_bytes": device_lib.compiled_bytes(compiled),
            }
            print(f"{key:>24}: compiled and warmed up in {info[key]['compile_seconds']:.0f} s")
        for dtype in dtypes:
            runs[f"matmul/{dtype}"], _ = device_lib.matmul_step(args.matmul, dtype)
            jax.block_until_ready(runs[f"matmul/{dtype}"]())
        times: dict[str, list[float]] = {name: [] for name in runs}
        for _ in range(args.repeats):
            for name, fn in runs.items():
                for _ in range(3 if name.startswith("matmul/") else 1):
                    start = time.perf_counter()
                    jax.block_until_ready(fn())
                    times[name].append(time.perf_counter() - start)
        for dtype in dtypes:
            matmul_rate[dtype] = 2.0 * args.matmul**3 / statistics.median(times[f"matmul/{dtype}"])
            print(
                f"{dtype} matmul {args.matmul}^3: {matmul_rate[dtype] / 1e9:.1f} GFLOP/s "
                f"(median of {len(times[f'matmul/{dtype}'])})"
            )
        records = device_lib.jpeg_records(
            max(4 * b, 16), args.height, args.width, num_objects, int(combos.shape[0])
        )
        fed = device_lib.pipeline_rate(records, b, args.height, args.width, args.workers)
        print(f"input pipeline (batch {b}, {args.workers} worker processes): {fed:.1f} examples/s")
        for key, r in info.items():
            t = statistics.median(times[key])
            r.update(
                seconds=t,
                times=times[key],
                examples_per_s=b / t,
                flops_per_s=r["flops"] / t,
                matmul_fraction=r["flops"] / t / matmul_rate[r["dtype"]],
                pipeline_examples_per_s=fed,
            )
            mem = r["compiled_bytes"]
            print(
                f"{key:>24}: {t:7.3f} s/step (runs {', '.join(f'{x:.2f}' for x in times[key])}), "
                f"{b / t:7.2f} examples/s, {r['flops'] / 1e9:8.1f} GFLOP/step, "
                f"{r['flops'] / t / 1e9:7.1f} GFLOP/s = {r['matmul_fraction']:6.1%} of the "
                f"{r['dtype']} matmul rate, compile {r['compile_seconds']:.0f} s, "
                f"{'?' if mem is None else f'{mem / 2**20:.0f}'} MiB; input pipeline "
                f"{fed / (b / t):.2f}x the step's rate"
            )
            results[key] = r
        for dtype in dtypes:
            if multi:
                base = results.get(f"{cfg.backbone.arch}:ours/{dtype}/b{b}")
                for arch in list(cfgs)[1:]:
                    o = results.get(f"{arch}:ours/{dtype}/b{b}")
                    if base and o:
                        print(
                            f"{arch} vs {cfg.backbone.arch} ({dtype}, batch {b}): "
                            f"{o['examples_per_s'] / base['examples_per_s']:.2f}x examples/s, "
                            f"{o['flops'] / base['flops']:.2f}x FLOPs per step"
                        )
                continue
            ours = results.get(f"ours/{dtype}/b{b}")
            for other in ("ours-dense", "paper"):
                o = results.get(f"{other}/{dtype}/b{b}")
                if ours and o:
                    speed = ours["examples_per_s"] / o["examples_per_s"]
                    fl = o["flops"] / ours["flops"]
                    print(
                        f"ours vs {other} ({dtype}, batch {b}): {speed:.2f}x examples/s, "
                        f"{fl:.2f}x fewer FLOPs per step"
                    )
            if dtype != "float32" and "float32" in dtypes and f"ours/{dtype}/b{b}" in results:
                speed = ours["examples_per_s"] / results[f"ours/float32/b{b}"]["examples_per_s"]
                print(f"ours {dtype} vs float32 (batch {b}): {speed:.2f}x examples/s")
    peak = device_lib.peak_device_bytes(device)
    print(
        "peak device memory: "
        + ("not reported by this backend" if peak is None else f"{peak / 2**30:.2f} GiB")
    )
    summary = {
        "config": vars(args),
        "device": device.device_kind,
        "matmul_flops_per_s": matmul_rate,
        "peak_device_bytes": peak,
        "results": results,
    }
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)
    return summary


if __name__ == "__main__":
    main()
