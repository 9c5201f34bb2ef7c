"""The Predictor's rate on one 240 x 427 frame (a 20BN video's size), per backbone, side by side.

    python -m benchmarks.predict_frame [--backbone resnet50,dinov2_vits14] [--repeats 5]

For each backbone, the ``paper`` preset's network (random weights: the rate does not depend on
them) on the 20BN domain's layout, wrapped in :class:`gp_jax.infer.Predictor` with 20BN's
frame size (240 x 496, the frame padded as in training), predicts every proposition of one
uint8 frame with a box for every object: the whole of ``Predictor.predict`` (resize and pad,
normalise, backbone, RoIAlign, head). Reports the median seconds per frame of ``--repeats``
calls after one warm-up call (which compiles), interleaved across backbones.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from gp_jax import model
from gp_jax.envs import twentybn
from gp_jax.infer import Predictor
from gp_jax.pddl.combos import Layout


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--backbone", default="resnet50,dinov2_vits14")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--dtype", default="float32", choices=model.DTYPES)
    args = parser.parse_args(argv)
    layout = Layout.from_pddl(twentybn.load_pddl())
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (240, 427, 3), dtype=np.uint8)
    boxes = {o: [10.0 + 20 * i, 20.0, 200.0 + 20 * i, 220.0] for i, o in enumerate(layout.objects)}
    meta = {"input": {"height": 240, "width": 496, "target_height": None}}
    predictors = {}
    for arch in (a.strip() for a in args.backbone.split(",") if a.strip()):
        cfg = model.model_config("paper")
        if model.dinov2.is_dinov2(arch):
            cfg = model.dinov2_model_config(cfg, arch)
        net = model.build_model(cfg, layout.num_predicates, dtype=model.compute_dtype(args.dtype))
        variables = net.init(
            jax.random.PRNGKey(0), jnp.zeros((1, 240, 496, 3)), jnp.zeros((1, len(boxes), 4)),
            jnp.ones((1, len(boxes)), bool), jnp.asarray(layout.table),
        )  # fmt: skip
        predictors[arch] = Predictor(net, variables, layout, meta)
        start = time.perf_counter()
        predictors[arch].predict(frame, boxes)
        print(f"{arch}: first call (compiles) {time.perf_counter() - start:.1f} s")
    times: dict[str, list[float]] = {a: [] for a in predictors}
    for _ in range(args.repeats):
        for arch, p in predictors.items():
            start = time.perf_counter()
            p.predict(frame, boxes)
            times[arch].append(time.perf_counter() - start)
    device = jax.devices()[0]
    print(
        f"jax {jax.__version__} on {device.platform} ({device.device_kind}); one 240x427 frame, "
        f"{len(layout.objects)} objects, {len(layout.propositions)} propositions, {args.dtype}"
    )
    out = {}
    for arch, t in times.items():
        out[arch] = statistics.median(t)
        print(
            f"{arch:>15}: {out[arch] * 1e3:8.1f} ms/frame = {1 / out[arch]:6.2f} frames/s "
            f"(runs {', '.join(f'{x * 1e3:.0f}' for x in t)} ms)"
        )
    return out


if __name__ == "__main__":
    main()
