"""Importer of torchvision ResNet state dicts onto the Flax backbone."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from safetensors.numpy import save_file

from gp_jax import model
from gp_jax.model import weights
from gp_jax.model.resnet import ResNet


def torchvision_resnet_shapes(arch: str, width: int = 64) -> dict[str, tuple[int, ...]]:
    """State-dict keys and shapes of torchvision's resnet18/34/50 (written from its definition)."""
    block, blocks = {
        "resnet18": ("basic", (2, 2, 2, 2)),
        "resnet34": ("basic", (3, 4, 6, 3)),
        "resnet50": ("bottleneck", (3, 4, 6, 3)),
    }[arch]
    expansion = 1 if block == "basic" else 4
    shapes: dict[str, tuple[int, ...]] = {}

    def bn(name: str, c: int) -> None:
        for leaf in ("weight", "bias", "running_mean", "running_var"):
            shapes[f"{name}.{leaf}"] = (c,)
        shapes[f"{name}.num_batches_tracked"] = ()

    shapes["conv1.weight"] = (width, 3, 7, 7)
    bn("bn1", width)
    inplanes = width
    for s, n in enumerate(blocks):
        planes = width * 2**s
        for b in range(n):
            p = f"layer{s + 1}.{b}"
            if block == "basic":
                shapes[f"{p}.conv1.weight"] = (planes, inplanes, 3, 3)
                shapes[f"{p}.conv2.weight"] = (planes, planes, 3, 3)
                bn(f"{p}.bn1", planes)
                bn(f"{p}.bn2", planes)
            else:
                shapes[f"{p}.conv1.weight"] = (planes, inplanes, 1, 1)
                shapes[f"{p}.conv2.weight"] = (planes, planes, 3, 3)
                shapes[f"{p}.conv3.weight"] = (planes * 4, planes, 1, 1)
                for i, c in ((1, planes), (2, planes), (3, planes * 4)):
                    bn(f"{p}.bn{i}", c)
            if b == 0 and (s > 0 or inplanes != planes * expansion):
                shapes[f"{p}.downsample.0.weight"] = (planes * expansion, inplanes, 1, 1)
                bn(f"{p}.downsample.1", planes * expansion)
            inplanes = planes * expansion
    shapes["fc.weight"] = (1000, inplanes)
    shapes["fc.bias"] = (1000,)
    return shapes


def random_state(shapes: dict[str, tuple[int, ...]], seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    state = {}
    for k, s in shapes.items():
        if k.endswith("num_batches_tracked"):
            state[k] = np.array(7, np.int64)
        elif k.endswith("running_var"):
            state[k] = rng.uniform(0.5, 2.0, s).astype(np.float32)
        else:
            state[k] = rng.normal(size=s).astype(np.float32)
    return state


@pytest.mark.parametrize("arch", ["resnet18", "resnet34", "resnet50"])
def test_paper_width_backbones_accept_torchvision_state_dict_layout(arch):
    """Every Flax variable of the stride-16 cut has a torchvision key of the right shape."""
    net = ResNet(arch=arch, num_stages=3, frozen=True)
    abstract = jax.eval_shape(net.init, jax.random.key(0), jnp.zeros((1, 64, 64, 3)))
    state = {k: np.zeros(s, np.float32) for k, s in torchvision_resnet_shapes(arch).items()}
    loaded = weights.torchvision_to_flax(state, abstract, prefix=())
    kernel = loaded["params"]["layer3"]["0"]["conv1"]["kernel"]
    assert kernel.shape == state["layer3.0.conv1.weight"].transpose(2, 3, 1, 0).shape
    assert model.stage_channels(arch, 64, 3) == (1024 if arch == "resnet50" else 256)


@pytest.fixture(scope="module")
def tiny_resnet():
    net = ResNet(arch="resnet18", width=4, num_stages=3, frozen=True)
    x = jnp.asarray(np.random.default_rng(1).normal(size=(1, 20, 24, 3)), jnp.float32)
    variables = jax.jit(net.init)(jax.random.key(0, impl="rbg"), x)  # rbg: fast compile
    return net, variables, x


def test_imported_conv1_output_equals_numpy_convolution(tiny_resnet):
    net, variables, x = tiny_resnet
    state = random_state(torchvision_resnet_shapes("resnet18", width=4))
    loaded = weights.torchvision_to_flax(state, variables, prefix=())
    bn = loaded["batch_stats"]["layer2"]["0"]["downsample"]["1"]
    np.testing.assert_array_equal(bn["var"], state["layer2.0.downsample.1.running_var"])
    np.testing.assert_array_equal(
        loaded["params"]["layer1"]["1"]["bn2"]["scale"], state["layer1.1.bn2.weight"]
    )
    _, inter = jax.jit(
        lambda v, x: net.apply(v, x, capture_intermediates=True, mutable=["intermediates"])
    )(loaded, x)
    got = np.asarray(inter["intermediates"]["conv1"]["__call__"][0])[0]  # [10, 12, 4]

    # torch Conv2d(3, 4, 7, stride=2, padding=3, bias=False): cross-correlation, weight OIHW.
    w = state["conv1.weight"]
    img = np.pad(np.asarray(x)[0], ((3, 3), (3, 3), (0, 0)))
    want = np.zeros_like(got)
    for i in range(got.shape[0]):
        for j in range(got.shape[1]):
            patch = img[2 * i : 2 * i + 7, 2 * j : 2 * j + 7, :]  # [7, 7, 3]
            want[i, j] = np.einsum("hwc,ochw->o", patch, w)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)

    # The rest of the stem as torch computes it in eval mode: bn1 on running statistics, ReLU,
    # MaxPool2d(3, stride=2, padding=1) (padding never wins the max).
    bn = (want - state["bn1.running_mean"]) / np.sqrt(state["bn1.running_var"] + 1e-5)
    act = np.maximum(bn * state["bn1.weight"] + state["bn1.bias"], 0.0)
    padded = np.pad(act, ((1, 1), (1, 1), (0, 0)), constant_values=-np.inf)
    pooled = np.stack(
        [
            np.stack(
                [padded[2 * i : 2 * i + 3, 2 * j : 2 * j + 3].max(axis=(0, 1)) for j in range(6)]
            )
            for i in range(5)
        ]
    )
    stem = np.asarray(inter["intermediates"]["__call__"][0]["stem"])[0]
    np.testing.assert_allclose(stem, pooled, rtol=1e-4, atol=1e-4)


def test_load_torchvision_reads_safetensors_and_npz(tmp_path):
    cfg = model.model_config("tiny")
    net = model.build_model(cfg, num_predicates=3)
    args = (jnp.zeros((1, 32, 32, 3)), jnp.zeros((1, 2, 4)), jnp.ones((1, 2), bool))
    abstract = jax.eval_shape(
        net.init, jax.random.key(0), *args, jnp.asarray([[0, -1], [0, 1]], jnp.int32)
    )
    shapes = torchvision_resnet_shapes("resnet18", width=4)
    # The tiny preset has one block per stage: keep those keys (plus layer4/fc, ignored).
    shapes = {
        k: s for k, s in shapes.items() if not (k.startswith("layer") and k.split(".")[1] != "0")
    }
    state = random_state(shapes)
    save_file({k: v for k, v in state.items()}, str(tmp_path / "w.safetensors"))
    np.savez(tmp_path / "w.npz", **state)
    for name in ("w.safetensors", "w.npz"):
        loaded = weights.load_torchvision(tmp_path / name, abstract, cfg)
        kernel = loaded["params"]["backbone"]["layer3"]["0"]["conv2"]["kernel"]
        np.testing.assert_array_equal(kernel, state["layer3.0.conv2.weight"].transpose(2, 3, 1, 0))
        # Head variables are left alone.
        assert loaded["params"]["head"]["0"]["conv1"]["kernel"].shape == (
            abstract["params"]["head"]["0"]["conv1"]["kernel"].shape
        )


def test_a_file_exported_for_another_arch_is_refused(tmp_path):
    cfg = model.model_config("tiny")  # resnet18 backbone
    path = tmp_path / "r50.safetensors"
    save_file({"conv1.weight": np.zeros((4, 3, 7, 7), np.float32)}, str(path), {"arch": "resnet50"})
    with pytest.raises(
        weights.WeightsError, match="exported for resnet50, but the model's backbone is resnet18"
    ):
        weights.load_torchvision(path, {"params": {}}, cfg)


def test_importer_errors_name_key_and_shapes(tiny_resnet):
    _, variables, _ = tiny_resnet
    shapes = torchvision_resnet_shapes("resnet18", width=4)
    state = random_state(shapes)
    missing = dict(state)
    del missing["layer2.1.bn1.running_mean"]
    with pytest.raises(weights.WeightsError, match=r"missing key layer2\.1\.bn1\.running_mean"):
        weights.torchvision_to_flax(missing, variables, prefix=(), source="x.safetensors")
    wrong = dict(state)
    wrong["layer1.0.conv2.weight"] = np.zeros((4, 4, 5, 5), np.float32)
    with pytest.raises(weights.WeightsError) as err:
        weights.torchvision_to_flax(wrong, variables, prefix=(), source="x.safetensors")
    text = str(err.value)
    assert "x.safetensors" in text and "layer1.0.conv2.weight" in text
    assert "(4, 4, 5, 5)" in text and "(3, 3, 4, 4)" in text
    # A resnet50 file for a resnet18 model: shapes and extra keys are reported.
    r50 = {k: np.zeros(s, np.float32) for k, s in torchvision_resnet_shapes("resnet50", 4).items()}
    with pytest.raises(
        weights.WeightsError,
        match=r"(?s)shape mismatch for layer1\.0\.conv1\.weight.*unexpected key layer1\.0\.bn3",
    ):
        weights.torchvision_to_flax(r50, variables, prefix=())


def test_unreadable_files_give_clear_errors(tmp_path):
    with pytest.raises(weights.WeightsError, match="not found"):
        weights.load_state_dict(tmp_path / "nope.safetensors")
    (tmp_path / "w.bin").write_bytes(b"1234")
    with pytest.raises(weights.WeightsError, match="unknown weights format"):
        weights.load_state_dict(tmp_path / "w.bin")
    (tmp_path / "bad.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(weights.WeightsError, match=r"bad\.safetensors: cannot read"):
        weights.load_state_dict(tmp_path / "bad.safetensors")


@pytest.mark.skipif(importlib.util.find_spec("torch") is not None, reason="torch is installed")
def test_without_torch_pth_and_export_explain_what_to_do(tmp_path, capsys):
    (tmp_path / "w.pth").write_bytes(b"x")
    with pytest.raises(weights.WeightsError, match="needs torch, which is not installed"):
        weights.load_state_dict(tmp_path / "w.pth")
    out = tmp_path / "r50.safetensors"
    assert weights.main(["export", "--arch", "resnet50", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "needs torch and torchvision" in err and "pip install torch torchvision" in err
    assert not out.exists()
    # The documented command itself: exit status 2, the message, no traceback or warning.
    proc = subprocess.run(
        [sys.executable, "-m", "gp_jax.model.weights", "export", "--arch", "resnet18"]
        + ["--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("error: exporting torchvision weights needs torch"), proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr


def test_missing_weights_warning_is_loud_and_says_how_to_fix():
    cfg = model.model_config("paper")
    text = weights.missing_weights_warning(cfg)
    assert "NO PRETRAINED WEIGHTS" in text and "FROZEN" in text
    assert "python -m gp_jax.model.weights export --arch resnet50" in text
    with pytest.warns(UserWarning, match="NO PRETRAINED WEIGHTS"):
        assert weights.warn_missing_weights(cfg) == text
