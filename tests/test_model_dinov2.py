"""DINOv2 backbone: the imported Flax ViT against a NumPy reference written from the
architecture's definition (Hugging Face ``Dinov2Model``), on random weights of a tiny
configuration; the weight import's errors; the backbone under the predicate network."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import traverse_util
from safetensors.numpy import save_file

from gp_jax import model
from gp_jax.model import dinov2, dinov2_weights
from gp_jax.model.weights import WeightsError

TINY = dict(model.predicate_net.TINY_VIT)  # hidden 16, 2 layers, 2 heads, 4 x 4 positions
C, P, SIDE = TINY["hidden_size"], TINY["patch_size"], TINY["image_size"] // TINY["patch_size"]


def random_state(seed: int = 0, layers: int = TINY["num_layers"]) -> dict[str, np.ndarray]:
    """A ``Dinov2Model`` state dict (Hugging Face keys and layouts) of random weights."""
    rng = np.random.default_rng(seed)

    def r(*shape: int, scale: float = 0.3) -> np.ndarray:
        return (scale * rng.standard_normal(shape)).astype(np.float32)

    m = C * TINY["mlp_ratio"]
    state = {
        "embeddings.cls_token": r(1, 1, C),
        "embeddings.mask_token": r(1, C),
        "embeddings.position_embeddings": r(1, 1 + SIDE * SIDE, C),
        "embeddings.patch_embeddings.projection.weight": r(C, 3, P, P, scale=0.05),
        "embeddings.patch_embeddings.projection.bias": r(C),
        "layernorm.weight": 1 + r(C),
        "layernorm.bias": r(C),
    }
    for i in range(layers):
        k = f"encoder.layer.{i}"
        for n in ("norm1", "norm2"):
            state[f"{k}.{n}.weight"], state[f"{k}.{n}.bias"] = 1 + r(C), r(C)
        for n in ("attention.attention.query", "attention.attention.key",
                  "attention.attention.value", "attention.output.dense"):  # fmt: skip
            state[f"{k}.{n}.weight"], state[f"{k}.{n}.bias"] = r(C, C), r(C)
        state[f"{k}.mlp.fc1.weight"], state[f"{k}.mlp.fc1.bias"] = r(m, C), r(m)
        state[f"{k}.mlp.fc2.weight"], state[f"{k}.mlp.fc2.bias"] = r(C, m), r(C)
        state[f"{k}.layer_scale1.lambda1"] = 1 + r(C)
        state[f"{k}.layer_scale2.lambda1"] = 1 + r(C)
    return state


# ---------------------------------------------------------------------------------------
# The NumPy reference (float64), from the definition


def _layer_norm(x: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    mu = x.mean(-1, keepdims=True)
    var = ((x - mu) ** 2).mean(-1, keepdims=True)
    return (x - mu) / np.sqrt(var + 1e-6) * w + b


def _linear(x: np.ndarray, state: dict, key: str) -> np.ndarray:
    return x @ state[f"{key}.weight"].astype(np.float64).T + state[f"{key}.bias"]


def _cubic_weight(d: float, a: float = -0.75) -> float:
    d = abs(d)
    if d <= 1:
        return (a + 2) * d**3 - (a + 3) * d**2 + 1
    if d < 2:
        return a * d**3 - 5 * a * d**2 + 8 * a * d - 4 * a
    return 0.0


def _bicubic(grid: np.ndarray, out_h: int, out_w: int) -> np.ndarray:
    """[S, S, C] -> [out_h, out_w, C]: torch.nn.functional.interpolate(mode="bicubic",
    align_corners=False), written out pixel by pixel (border samples repeated)."""
    sh, sw, _ = grid.shape
    out = np.zeros((out_h, out_w, grid.shape[-1]))
    for i in range(out_h):
        y = (i + 0.5) * sh / out_h - 0.5
        y0 = math.floor(y)
        for j in range(out_w):
            x = (j + 0.5) * sw / out_w - 0.5
            x0 = math.floor(x)
            for dy in range(-1, 3):
                wy = _cubic_weight(y - (y0 + dy))
                for dx in range(-1, 3):
                    wx = _cubic_weight(x - (x0 + dx))
                    yy, xx = min(max(y0 + dy, 0), sh - 1), min(max(x0 + dx, 0), sw - 1)
                    out[i, j] += wy * wx * grid[yy, xx]
    return out


def reference(state: dict, images: np.ndarray, heads: int = TINY["num_heads"]) -> np.ndarray:
    """``Dinov2Model``'s last hidden state [B, 1 + Hp * Wp, C] of NHWC normalised images."""
    s = {k: v.astype(np.float64) for k, v in state.items()}
    b, h, w, _ = images.shape
    gh, gw = h // P, w // P
    x = images[:, : gh * P, : gw * P].astype(np.float64)
    # the patch convolution: each 14 x 14 x 3 patch against each output channel's filter
    patches = x.reshape(b, gh, P, gw, P, 3).transpose(0, 1, 3, 5, 2, 4)  # [B, gh, gw, 3, P, P]
    kernel = s["embeddings.patch_embeddings.projection.weight"]  # [C, 3, P, P]
    tokens = np.einsum("bijcyx,ocyx->bijo", patches, kernel).reshape(b, gh * gw, C)
    tokens = tokens + s["embeddings.patch_embeddings.projection.bias"]
    tokens = np.concatenate([np.repeat(s["embeddings.cls_token"], b, 0), tokens], axis=1)
    pos = s["embeddings.position_embeddings"]
    if not (gh * gw == SIDE * SIDE and h == w):
        grid = _bicubic(pos[0, 1:].reshape(SIDE, SIDE, C), gh, gw).reshape(1, gh * gw, C)
        pos = np.concatenate([pos[:, :1], grid], axis=1)
    x = tokens + pos
    d = C // heads
    for i in range(TINY["num_layers"]):
        k = f"encoder.layer.{i}"
        y = _layer_norm(x, s[f"{k}.norm1.weight"], s[f"{k}.norm1.bias"])
        q, kk, v = (
            _linear(y, s, f"{k}.attention.attention.{n}").reshape(b, -1, heads, d)
            for n in ("query", "key", "value")
        )
        logits = np.einsum("bqhd,bkhd->bhqk", q, kk) / math.sqrt(d)
        attn = np.exp(logits - logits.max(-1, keepdims=True))
        attn /= attn.sum(-1, keepdims=True)
        y = np.einsum("bhqk,bkhd->bqhd", attn, v).reshape(b, -1, C)
        x = x + _linear(y, s, f"{k}.attention.output.dense") * s[f"{k}.layer_scale1.lambda1"]
        y = _layer_norm(x, s[f"{k}.norm2.weight"], s[f"{k}.norm2.bias"])
        y = _linear(y, s, f"{k}.mlp.fc1")
        y = 0.5 * y * (1 + np.vectorize(math.erf)(y / math.sqrt(2)))  # exact GELU
        x = x + _linear(y, s, f"{k}.mlp.fc2") * s[f"{k}.layer_scale2.lambda1"]
    return _layer_norm(x, s["layernorm.weight"], s["layernorm.bias"])


def _template(module, *inputs):
    """The module's variables as shapes only: the import replaces every array, and tracing
    instead of running init spares one compilation per initialiser."""
    return jax.eval_shape(module.init, jax.random.PRNGKey(0), *inputs)


def _random_variables(template, seed: int = 4):
    """Random float32 arrays of ``template``'s shapes (norm scales and variances near 1)."""
    rng = np.random.default_rng(seed)

    def value(path: tuple[str, ...], shape: tuple[int, ...]) -> jax.Array:
        noise = 0.1 * rng.standard_normal(shape)
        if path[-1] == "var":
            return jnp.asarray(1 + np.abs(noise), jnp.float32)
        return jnp.asarray((path[-1] == "scale") + noise, jnp.float32)

    flat = traverse_util.flatten_dict(template)
    return traverse_util.unflatten_dict({p: value(p, leaf.shape) for p, leaf in flat.items()})


def _flax_vit(state: dict, height: int, width: int, dtype=jnp.float32):
    vit = dinov2.Dinov2(**TINY_FIELDS, frozen=True, dtype=dtype)
    variables = _template(vit, jnp.zeros((1, height, width, 3)))
    return vit, dinov2_weights.dinov2_to_flax(state, variables, prefix=())


TINY_FIELDS = {
    "hidden_size": C, "num_layers": TINY["num_layers"], "num_heads": TINY["num_heads"],
    "mlp_ratio": TINY["mlp_ratio"], "image_size": TINY["image_size"], "patch_size": P,
}  # fmt: skip


@pytest.mark.parametrize(
    "height, width",
    [(240, 427), (224, 224), (56, 56), (70, 40)],
    ids=["20bn-frame", "224-square", "pretraining-grid", "portrait-remainder"],
)
def test_last_hidden_state_equals_the_reference(height, width):
    state = random_state()
    images = np.random.default_rng(1).standard_normal((2, height, width, 3)).astype(np.float32)
    vit, variables = _flax_vit(state, height, width)
    out = jax.jit(vit.apply)(variables, jnp.asarray(images))
    want = reference(state, images)
    got = np.asarray(out["last_hidden_state"], np.float64)
    assert got.shape == want.shape == (2, 1 + (height // P) * (width // P), C)
    err = np.abs(got - want).max() / np.abs(want).max()
    assert err < 1e-4, f"max relative error {err:.2e}"
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4 * np.abs(want).max())
    # the map the heads read: the patch tokens on the patch grid, row-major
    patch_map = np.asarray(out["patch_map"])
    assert patch_map.shape == (2, height // P, width // P, C)
    np.testing.assert_array_equal(
        patch_map.reshape(2, -1, C), np.asarray(out["last_hidden_state"])[:, 1:]
    )


def test_separable_interpolation_equals_the_pixel_by_pixel_definition():
    m = dinov2.bicubic_matrix(4, 9)
    np.testing.assert_allclose(m.sum(1), 1.0, atol=1e-12)  # weights of each sample sum to 1
    grid = np.random.default_rng(2).standard_normal((4, 4, 3))
    want = _bicubic(grid, 17, 30)
    got = np.einsum(
        "hi,ijc,wj->hwc", dinov2.bicubic_matrix(4, 17), grid, dinov2.bicubic_matrix(4, 30)
    )
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert want.shape == (17, 30, 3) and np.abs(want).max() > 0


def test_interpolation_matrix_equals_torch_where_installed():
    torch = pytest.importorskip("torch")
    for n_in, n_out in ((37, 17), (37, 35), (4, 9), (37, 16)):
        eye = torch.eye(n_in, dtype=torch.float64).reshape(n_in, 1, n_in, 1)
        out = torch.nn.functional.interpolate(
            eye, size=(n_out, 1), mode="bicubic", align_corners=False
        )  # column k: the resampled k-th unit vector
        want = out.reshape(n_in, n_out).T.numpy()
        np.testing.assert_allclose(dinov2.bicubic_matrix(n_in, n_out), want, atol=1e-12)


def test_every_tensor_is_mapped_and_bad_files_name_the_key(tmp_path):
    state = random_state()
    vit = dinov2.Dinov2(**TINY_FIELDS)
    variables = _template(vit, jnp.zeros((1, 56, 56, 3)))
    flat = jax.tree_util.tree_leaves(variables)
    assert len(flat) == len(state) == len(dinov2_weights.key_map(TINY["num_layers"]))
    loaded = dinov2_weights.dinov2_to_flax(state, variables, prefix=())
    np.testing.assert_array_equal(
        loaded["params"]["layer1"]["query"]["kernel"],
        state["encoder.layer.1.attention.attention.query.weight"].T,
    )
    np.testing.assert_array_equal(loaded["params"]["mask_token"], state["embeddings.mask_token"])

    missing = {k: v for k, v in state.items() if k != "encoder.layer.1.mlp.fc2.bias"}
    extra = {**state, "encoder.layer.2.norm1.weight": np.ones(C, np.float32)}
    wrong = {**state, "embeddings.position_embeddings": np.zeros((1, 1 + 37 * 37, C), np.float32)}
    cases = {
        "missing key encoder.layer.1.mlp.fc2.bias": missing,
        "unexpected key encoder.layer.2.norm1.weight": extra,
        "shape mismatch for embeddings.position_embeddings": wrong,
    }
    for why, bad in cases.items():
        with pytest.raises(WeightsError, match=why.replace(".", r"\.")):
            dinov2_weights.dinov2_to_flax(bad, variables, prefix=())
    # through the file, as --config.backbone_weights reads it
    cfg = model.dinov2_model_config(model.model_config("tiny"), tiny=True)
    net = model.build_model(cfg, 2)
    net_vars = _template(net, *_net_inputs(56, 56))
    path = tmp_path / "model.safetensors"
    save_file(missing, str(path))
    with pytest.raises(
        WeightsError, match=rf"(?s){path}.*missing key encoder\.layer\.1\.mlp\.fc2\.bias"
    ):
        dinov2_weights.load_dinov2(path, net_vars, cfg)
    save_file(state, str(path))
    out = dinov2_weights.load_dinov2(path, net_vars, cfg)
    np.testing.assert_array_equal(
        out["params"]["backbone"]["cls_token"], state["embeddings.cls_token"]
    )


def _net_inputs(height: int, width: int, b: int = 2):
    images = jnp.asarray(
        np.random.default_rng(3).standard_normal((b, height, width, 3)), jnp.float32
    )
    boxes = jnp.asarray([[[2, 3, 40, 50], [20, 10, width - 1, height - 1]]] * b, jnp.float32)
    return images, boxes, jnp.ones((b, 2), bool), jnp.asarray([[0, 1], [1, -1], [0, -1]], jnp.int32)


def test_the_heads_read_the_patch_map_once_per_image_and_bfloat16_follows_float32():
    cfg = model.dinov2_model_config(model.model_config("tiny"), tiny=True)
    assert model.normalization(cfg) == {
        "mean": list(model.IMAGENET_MEAN), "std": list(model.IMAGENET_STD),
    }  # fmt: skip
    net = model.build_model(cfg, 3)
    inputs = _net_inputs(64, 128)
    # random values on init's shapes: compiling init (one threefry per variable) takes 15 s
    # on 2 cores, and op by op the ViT compiles each of its ops apart
    variables = _random_variables(_template(net, *inputs))
    feats, vit_out = jax.jit(
        lambda v, x: (
            net.apply(v, x, method=net.features),
            net.apply(v, x, method=lambda m, x: m.backbone(x)),
        )
    )(variables, inputs[0])
    assert feats.shape == (2, 64 // P, 128 // P, C)
    np.testing.assert_array_equal(np.asarray(feats), np.asarray(vit_out["patch_map"]))
    logits, valid = jax.jit(net.apply)(variables, *inputs)
    assert logits.shape == (2, 3, 3) and bool(valid.all())
    low = model.build_model(cfg, 3, dtype=jnp.bfloat16)
    lo_logits, _ = jax.jit(low.apply)(variables, *inputs)
    assert lo_logits.dtype == jnp.float32 and bool(jnp.isfinite(lo_logits).all())
    scale = float(jnp.abs(logits).max())
    assert float(jnp.abs(lo_logits - logits).max()) < 0.05 * scale + 1e-3
    # frozen: no gradient reaches the backbone
    grads = jax.jit(jax.grad(lambda p: net.apply({**variables, "params": p}, *inputs)[0].sum()))(
        variables["params"]
    )
    assert all(float(jnp.abs(g).max()) == 0 for g in jax.tree_util.tree_leaves(grads["backbone"]))
    assert any(float(jnp.abs(g).max()) > 0 for g in jax.tree_util.tree_leaves(grads["head"]))


def test_own_domain_configs_take_the_dinov2_preset():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "configs" / "dnf_wce.py"
    spec = importlib.util.spec_from_file_location("dnf_wce", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    full = module.get_config("dinov2")
    assert full.preset == "dinov2" and full.model.backbone.arch == "dinov2_vits14"
    net = model.build_model(full.model, 3)
    assert net.vit == (384, 12, 6, 4, 518, 14) and net.frozen
    full.model.backbone.arch = "dinov2_vitb14"  # the arch alone picks the sizes
    assert model.build_model(full.model, 3).vit == (768, 12, 12, 4, 518, 14)
    quick = module.get_config("dinov2,quick")
    assert quick.model.preset == "tiny" and model.build_model(quick.model, 3).vit[0] == C
    assert module.get_config("quick").model.backbone.arch == "resnet18"
    full.model.backbone.batch_norm = "adapted"
    with pytest.raises(ValueError, match="a ViT has no BatchNorm"):
        model.build_model(full.model, 3)
