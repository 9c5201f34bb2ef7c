"""The imported DINOv2 against Hugging Face ``transformers`` itself, on a real-size random model.

    python -m benchmarks.dinov2_exactness [--arch dinov2_vits14] [--sizes 240x427,224x224]

Needs torch and transformers (never gp_jax dependencies). Builds a random ``Dinov2Model`` of
``--arch``'s sizes (518 px pre-training grid, patch 14), perturbs its LayerScale and LayerNorm
weights away from their initial ones (so that every tensor matters), saves it with
``save_pretrained`` (the Hub's ``model.safetensors`` layout), imports that file with
:func:`gp_jax.model.dinov2_weights.load_dinov2` into the predicate network's backbone, and
compares the last hidden state of both on the same normalised images at every size: the
20BN frame size (non-square, interpolated position embeddings) and 224 x 224. Prints the
largest error relative to the reference's largest magnitude; exits 1 above ``--tol``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from gp_jax import model
from gp_jax.model import dinov2, dinov2_weights


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--arch", default="dinov2_vits14", choices=sorted(dinov2.ARCHS))
    parser.add_argument("--sizes", default="240x427,224x224", help="comma list of HxW")
    parser.add_argument("--batch", type=int, default=2)
    parser.add_argument("--tol", type=float, default=1e-4)
    args = parser.parse_args(argv)
    try:
        import torch
        from transformers import Dinov2Config, Dinov2Model
    except ImportError as err:
        print(f"needs torch and transformers ({err.name} is not installed)", file=sys.stderr)
        return 2
    import transformers

    sizes = dinov2.arch_config(args.arch)
    hf_cfg = Dinov2Config(
        hidden_size=sizes["hidden_size"],
        num_hidden_layers=sizes["num_layers"],
        num_attention_heads=sizes["num_heads"],
        mlp_ratio=sizes["mlp_ratio"],
        image_size=sizes["image_size"],
        patch_size=sizes["patch_size"],
    )
    torch.manual_seed(0)
    ref = Dinov2Model(hf_cfg).eval()
    with torch.no_grad():  # random LayerScale / LayerNorm / mask token: every tensor counts
        for name, p in ref.named_parameters():
            if "layer_scale" in name or "norm" in name or "mask_token" in name:
                p.add_(0.2 * torch.randn_like(p))
    cfg = model.dinov2_model_config(model.model_config("paper"), args.arch)
    net = model.build_model(cfg, 1)
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        ref.save_pretrained(tmp)
        path = Path(tmp) / "model.safetensors"
        print(
            f"torch {torch.__version__}, transformers {transformers.__version__}, jax "
            f"{jax.__version__} on {jax.devices()[0].platform}; {args.arch}: "
            f"{sum(p.numel() for p in ref.parameters())} parameters in {path.name}"
        )
        for spec in args.sizes.split(","):
            h, w = (int(v) for v in spec.lower().split("x"))
            images = np.random.default_rng(h * w).standard_normal((args.batch, h, w, 3))
            images = images.astype(np.float32)
            boxes = jnp.asarray([[[0, 0, 20, 20]]] * args.batch, jnp.float32)
            variables = net.init(
                jax.random.PRNGKey(0), jnp.asarray(images[:1]), boxes[:1],
                jnp.ones((1, 1), bool), jnp.zeros((1, 1), jnp.int32),
            )  # fmt: skip
            variables = dinov2_weights.load_dinov2(path, variables, cfg)
            got = net.apply(variables, jnp.asarray(images), method=lambda m, x: m.backbone(x))
            got = np.asarray(got["last_hidden_state"], np.float64)
            with torch.no_grad():
                want = ref(pixel_values=torch.from_numpy(images).permute(0, 3, 1, 2))
            want = want.last_hidden_state.double().numpy()
            err = float(np.abs(got - want).max() / np.abs(want).max())
            worst = max(worst, err)
            print(
                f"{h}x{w}: last hidden state {want.shape}, max |ours - transformers| / "
                f"max |transformers| = {err:.2e} ({'ok' if err <= args.tol else 'TOO LARGE'})"
            )
    return 0 if worst <= args.tol else 1


if __name__ == "__main__":
    sys.exit(main())
