"""Import a Hugging Face ``Dinov2Model`` ``model.safetensors`` into the Flax DINOv2 backbone.

Every tensor of the file has one place (:func:`key_map`), Hugging Face key -> Flax path
under ``params/<prefix>``::

    embeddings.cls_token / mask_token / position_embeddings   -> cls_token / mask_token / ...
    embeddings.patch_embeddings.projection.weight [C, 3, 14, 14] -> patch_embed/kernel [14, 14, 3, C]
    encoder.layer.{i}.norm1.weight / .bias                     -> layer{i}/norm1/scale / bias
    encoder.layer.{i}.attention.attention.query.weight [out, in] -> layer{i}/query/kernel [in, out]
        (key, value alike; attention.output.dense -> out)
    encoder.layer.{i}.layer_scale1.lambda1                     -> layer{i}/layer_scale1
    encoder.layer.{i}.mlp.fc1 / fc2, norm2, layer_scale2       -> layer{i}/fc1 / fc2 / ...
    layernorm.weight / .bias                                   -> layernorm/scale / bias

A key of the file that the model has no place for, a variable of the model the file lacks,
or a tensor of the wrong shape is a :class:`~gp_jax.model.weights.WeightsError` that names
the key. Nothing is downloaded: the user fetches ``model.safetensors`` of
``facebook/dinov2-small`` (``dinov2_vits14``) or ``facebook/dinov2-base`` (``dinov2_vitb14``)
once.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from flax import traverse_util
from flax.core import unfreeze

from gp_jax.model.weights import BACKBONE, WeightsError, load_state_dict, raise_problems

_EMBEDDINGS = {
    "embeddings.cls_token": ("cls_token",),
    "embeddings.mask_token": ("mask_token",),
    "embeddings.position_embeddings": ("position_embeddings",),
}
_LINEAR = {
    "attention.attention.query": "query",
    "attention.attention.key": "key",
    "attention.attention.value": "value",
    "attention.output.dense": "out",
    "mlp.fc1": "fc1",
    "mlp.fc2": "fc2",
}


def key_map(num_layers: int) -> dict[str, tuple[tuple[str, ...], str]]:
    """{Hugging Face key: (Flax path under the backbone, transform)} of a ``num_layers`` ViT;
    transform is "" (as is), "linear" ([out, in] -> [in, out]) or "conv" (OIHW -> HWIO)."""
    out: dict[str, tuple[tuple[str, ...], str]] = {k: (v, "") for k, v in _EMBEDDINGS.items()}
    proj = "embeddings.patch_embeddings.projection"
    out[f"{proj}.weight"] = (("patch_embed", "kernel"), "conv")
    out[f"{proj}.bias"] = (("patch_embed", "bias"), "")
    for i in range(num_layers):
        hf, fx = f"encoder.layer.{i}", f"layer{i}"
        for norm in ("norm1", "norm2"):
            out[f"{hf}.{norm}.weight"] = ((fx, norm, "scale"), "")
            out[f"{hf}.{norm}.bias"] = ((fx, norm, "bias"), "")
        for scale in ("layer_scale1", "layer_scale2"):
            out[f"{hf}.{scale}.lambda1"] = ((fx, scale), "")
        for name, module in _LINEAR.items():
            out[f"{hf}.{name}.weight"] = ((fx, module, "kernel"), "linear")
            out[f"{hf}.{name}.bias"] = ((fx, module, "bias"), "")
    out["layernorm.weight"] = (("layernorm", "scale"), "")
    out["layernorm.bias"] = (("layernorm", "bias"), "")
    return out


def _convert(key: str, value: np.ndarray, transform: str) -> np.ndarray:
    if transform == "linear":
        if value.ndim != 2:
            raise WeightsError(f"{key}: a linear weight must be 2-D [out, in], got {value.shape}")
        return value.T
    if transform == "conv":
        if value.ndim != 4:
            raise WeightsError(
                f"{key}: a conv weight must be 4-D [O, I, kh, kw], got {value.shape}"
            )
        return np.transpose(value, (2, 3, 1, 0))
    return value


def _shape(x: Any) -> tuple[int, ...]:
    return tuple(x.shape) if hasattr(x, "shape") else tuple(np.shape(x))


def dinov2_to_flax(
    state: Mapping[str, np.ndarray],
    variables: Mapping[str, Any],
    prefix: Sequence[str] = (BACKBONE,),
    source: str = "state dict",
) -> dict[str, Any]:
    """Copy a ``Dinov2Model`` state dict onto the DINOv2 backbone under ``params/prefix``.

    Returns new variables (plain nested dicts), every backbone array replaced (float32);
    raises :class:`WeightsError` listing every missing, unexpected or misshapen key.
    """
    prefix = tuple(prefix)
    out = {k: traverse_util.flatten_dict(unfreeze(v)) for k, v in variables.items()}
    params = out.get("params", {})
    backbone = {p[len(prefix) :]: v for p, v in params.items() if p[: len(prefix)] == prefix}
    if not backbone:
        raise WeightsError(f"{source}: the variables have no backbone under {'/'.join(prefix)!r}")
    num_layers = len({p[0] for p in backbone if p[0].startswith("layer") and p[0][5:].isdigit()})
    mapping = key_map(num_layers)
    problems: list[str] = []
    placed: set[tuple[str, ...]] = set()
    for key in sorted(state):
        if key not in mapping:
            problems.append(
                f"unexpected key {key} {tuple(np.shape(state[key]))} (not in the model)"
            )
            continue
        rel, transform = mapping[key]
        if rel not in backbone:
            problems.append(f"unexpected key {key}: the model has no variable {'/'.join(rel)}")
            continue
        value = _convert(key, np.asarray(state[key]), transform)
        if value.shape != _shape(backbone[rel]):
            layout = f" (-> {value.shape} in Flax layout)" if transform else ""
            problems.append(
                f"shape mismatch for {key}: file has {tuple(np.shape(state[key]))}{layout}, "
                f"model expects {_shape(backbone[rel])}"
            )
            continue
        params[(*prefix, *rel)] = np.asarray(value, np.float32)
        placed.add(rel)
    inverse = {rel: key for key, (rel, _) in mapping.items()}
    for rel in sorted(set(backbone) - placed):
        key = inverse.get(rel, "/".join(rel))
        if key not in state:
            problems.append(f"missing key {key} (for params/{'/'.join(prefix + rel)})")
    raise_problems(source, "the DINOv2 backbone", problems)
    return {k: traverse_util.unflatten_dict(v) for k, v in out.items()}


def load_dinov2(
    path: str | os.PathLike,
    variables: Mapping[str, Any],
    cfg: Any = None,
    *,
    arch: str | None = None,
) -> dict[str, Any]:
    """Load a ``Dinov2Model`` ``model.safetensors`` onto a ``PredicateNet``'s DINOv2 backbone
    (``cfg``: the model config, or ``arch`` alone, naming the architecture in errors)."""
    arch = (arch or None) if cfg is None else cfg.backbone.arch
    state = load_state_dict(path)
    source = os.fspath(path) + (f" (model backbone {arch})" if arch else "")
    return dinov2_to_flax(state, variables, (BACKBONE,), source)
