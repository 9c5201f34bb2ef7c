"""Import torchvision ResNet weights into the Flax backbone; export them once where torch exists.

The Flax ResNet (:mod:`gp_jax.model.resnet`) uses torchvision's module names, so a state-dict key
maps to a variable path by splitting at dots:

    conv1.weight                      [O, I, kh, kw] -> params/backbone/conv1/kernel [kh, kw, I, O]
    layer2.0.bn1.weight / .bias       -> params/backbone/layer2/0/bn1/scale / bias
    layer2.0.downsample.1.running_mean / running_var
                                      -> batch_stats/backbone/layer2/0/downsample/1/mean / var

Keys of stages the model does not have (``layer4.*`` for the stride-16 cut, ``fc.*``) and
``num_batches_tracked`` are ignored; every Flax backbone variable must be found with the right
shape, and keys of stages the model does have must all be used, otherwise a ``WeightsError`` lists
each problem (key, expected and found shapes).

Nothing is downloaded at run time. On a machine with torch, torchvision and internet::

    python -m gp_jax.model.weights export --arch resnet50 --out resnet50.safetensors

writes torchvision's ImageNet weights (``IMAGENET1K_V1``, the ``pretrained=True`` weights the
paper's code used) as a safetensors file that :func:`load_torchvision` reads without torch.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from flax import traverse_util
from flax.core import unfreeze

logger = logging.getLogger(__name__)

BACKBONE = "backbone"
_PARAM_LEAVES = {"kernel": "weight", "scale": "weight", "bias": "bias"}
_STAT_LEAVES = {"mean": "running_mean", "var": "running_var"}
TORCHVISION_WEIGHTS = "IMAGENET1K_V1"
#: The Hugging Face repositories whose ``model.safetensors`` a DINOv2 backbone imports.
DINOV2_REPOS = {"dinov2_vits14": "facebook/dinov2-small", "dinov2_vitb14": "facebook/dinov2-base"}


class WeightsError(ValueError):
    """A weights file does not fit the model (missing keys, wrong shapes, unreadable file)."""


def load_state_dict(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a torchvision state dict: ``.safetensors``, ``.npz``, or ``.pth``/``.pt`` (needs torch).

    Returns:
      {key: float32 numpy array}.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise WeightsError(f"{path}: weights file not found")
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".safetensors":
            from safetensors.numpy import load_file

            state = dict(load_file(path))
        elif ext == ".npz":
            with np.load(path, allow_pickle=False) as data:
                state = {k: data[k] for k in data.files}
        elif ext in (".pth", ".pt"):
            try:
                import torch  # type: ignore[import-not-found]
            except ImportError:
                raise WeightsError(
                    f"{path}: reading a .pth state dict needs torch, which is not installed; "
                    "export it to .safetensors on a machine with torch "
                    "(python -m gp_jax.model.weights export ...) or convert it with "
                    "safetensors.torch.save_file"
                ) from None
            obj = torch.load(path, map_location="cpu", weights_only=True)
            if isinstance(obj, Mapping) and "state_dict" in obj:
                obj = obj["state_dict"]
            state = {k: v.detach().cpu().numpy() for k, v in obj.items()}
        else:
            raise WeightsError(
                f"{path}: unknown weights format {ext!r}; expected .safetensors, .npz or .pth"
            )
    except WeightsError:
        raise
    except Exception as err:  # corrupt file: name it
        raise WeightsError(f"{path}: cannot read weights ({type(err).__name__}: {err})") from err
    return {k: np.asarray(v) for k, v in state.items()}


def _torch_key(collection: str, path: tuple[str, ...]) -> str:
    leaves = _PARAM_LEAVES if collection == "params" else _STAT_LEAVES
    if path[-1] not in leaves:
        raise WeightsError(f"no torchvision name for Flax variable {collection}/{'/'.join(path)}")
    return ".".join((*path[:-1], leaves[path[-1]]))


def _shape(x: Any) -> tuple[int, ...]:
    # Works for arrays and for jax.ShapeDtypeStruct (variables from jax.eval_shape).
    return tuple(x.shape) if hasattr(x, "shape") else tuple(np.shape(x))


def _to_flax(key: str, value: np.ndarray, leaf: str) -> np.ndarray:
    if leaf == "kernel":
        if value.ndim != 4:
            raise WeightsError(
                f"{key}: a conv weight must be 4-D [O, I, kh, kw], got {value.shape}"
            )
        return np.transpose(value, (2, 3, 1, 0))  # OIHW -> HWIO
    return value


def torchvision_to_flax(
    state: Mapping[str, np.ndarray],
    variables: Mapping[str, Any],
    prefix: Sequence[str] = (BACKBONE,),
    source: str = "state dict",
) -> dict[str, Any]:
    """Copy a torchvision ResNet state dict onto the backbone variables.

    Args:
      state: {torchvision key: array}.
      variables: Flax variables ({"params": ..., "batch_stats": ...}) holding the backbone under
        ``prefix`` (e.g. ``PredicateNet``'s ``backbone``; ``()`` for a bare ``ResNet``).
      prefix: path of the backbone inside each collection.
      source: name of the file for error messages.

    Returns:
      New variables (plain nested dicts) with every backbone array replaced (float32).
    """
    prefix = tuple(prefix)
    out = {k: traverse_util.flatten_dict(unfreeze(v)) for k, v in variables.items()}
    problems: list[str] = []
    used: set[str] = set()
    stages: set[str] = set()
    for collection in ("params", "batch_stats"):
        flat = out.get(collection, {})
        for path, current in flat.items():
            if path[: len(prefix)] != prefix:
                continue
            rel = path[len(prefix) :]
            stages.add(rel[0])
            key = _torch_key(collection, rel)
            if key not in state:
                problems.append(
                    f"missing key {key} (for {collection}/{'/'.join(path)}, shape {_shape(current)})"
                )
                continue
            used.add(key)
            value = _to_flax(key, np.asarray(state[key]), rel[-1])
            if value.shape != _shape(current):
                layout = f" (-> {value.shape} in Flax layout)" if rel[-1] == "kernel" else ""
                problems.append(
                    f"shape mismatch for {key}: file has {tuple(np.shape(state[key]))}{layout}, "
                    f"model expects {_shape(current)}"
                )
                continue
            flat[path] = np.asarray(value, dtype=np.float32)
    if not stages:
        raise WeightsError(f"{source}: the variables have no backbone under {'/'.join(prefix)!r}")
    unexpected = sorted(
        k
        for k in state
        if k.split(".")[0] in stages and k not in used and not k.endswith("num_batches_tracked")
    )
    problems += [
        f"unexpected key {k} {tuple(np.shape(state[k]))} (architecture mismatch?)"
        for k in unexpected
    ]
    raise_problems(source, "the backbone", problems)
    return {k: traverse_util.unflatten_dict(v) for k, v in out.items()}


def raise_problems(source: str, what: str, problems: Sequence[str]) -> None:
    """A `WeightsError` listing (the first 20 of) `problems` of `source` for `what`, if any."""
    if problems:
        shown = "\n  ".join(problems[:20])
        more = f"\n  ... and {len(problems) - 20} more" if len(problems) > 20 else ""
        raise WeightsError(
            f"{source}: does not fit {what} ({len(problems)} problems):\n  {shown}{more}"
        )


def load_torchvision(
    path: str | os.PathLike,
    variables: Mapping[str, Any],
    cfg: Any = None,
    *,
    arch: str | None = None,
) -> dict[str, Any]:
    """Load a torchvision ResNet state dict file onto a ``PredicateNet``'s backbone.

    Args:
      path: ``.safetensors`` / ``.npz`` (or ``.pth`` with torch installed).
      variables: output of ``net.init``.
      cfg: the model config (used to name the architecture in errors).
      arch: the architecture's name instead of ``cfg``'s.

    Returns:
      New variables with the backbone replaced.
    """
    arch = (arch or None) if cfg is None else cfg.backbone.arch
    state = load_state_dict(path)
    exported = _file_arch(path)
    if arch is not None and exported is not None and exported != arch:
        raise WeightsError(
            f"{os.fspath(path)}: exported for {exported}, but the model's backbone is {arch} "
            "(set the model config's backbone.arch or export the matching weights)"
        )
    source = os.fspath(path) + (f" (model backbone {arch})" if arch else "")
    return torchvision_to_flax(state, variables, (BACKBONE,), source)


def _file_arch(path: str | os.PathLike) -> str | None:
    """The ``arch`` that :func:`export_torchvision` records in a safetensors header, if any."""
    if os.fspath(path).lower().endswith(".safetensors"):
        from safetensors import safe_open

        with safe_open(os.fspath(path), "np") as f:
            return (f.metadata() or {}).get("arch")
    return None


def missing_weights_warning(
    cfg: Any = None, *, arch: str | None = None, frozen: bool = False
) -> str:
    """The loud warning text for training without an ImageNet weights file (the model config
    ``cfg``, or its ``arch`` and ``frozen`` alone, name the backbone)."""
    if cfg is not None:
        arch, frozen = cfg.backbone.arch, bool(cfg.backbone.frozen)
    arch = arch or "resnet50"
    state = "FROZEN at random initialisation" if frozen else "trained from random initialisation"
    if arch.startswith("dinov2"):
        return (
            f"NO PRETRAINED WEIGHTS: the {arch} backbone is {state}. Download the Hugging Face "
            f"{DINOV2_REPOS.get(arch, 'facebook/dinov2-*')} model.safetensors once and pass it as "
            "--config.backbone_weights=model.safetensors."
        )
    return (
        f"NO PRETRAINED WEIGHTS: the {arch} backbone is {state}. Results will not match the "
        f"paper. Export ImageNet weights once with `python -m gp_jax.model.weights export --arch "
        f"{arch} --out {arch}.safetensors` (needs torch + torchvision + internet) and pass the file."
    )


def warn_missing_weights(cfg: Any = None, *, arch: str | None = None, frozen: bool = False) -> str:
    """Emit :func:`missing_weights_warning` as a ``UserWarning`` and a log error; return the text."""
    text = missing_weights_warning(cfg, arch=arch, frozen=frozen)
    logger.error(text)
    warnings.warn(text, UserWarning, stacklevel=2)
    return text


def export_torchvision(arch: str, out: str | os.PathLike) -> None:
    """Write torchvision's ImageNet weights for ``arch`` to a safetensors file (needs torch)."""
    from gp_jax.model.resnet import ARCHS

    if arch not in ARCHS:
        raise WeightsError(f"unknown arch {arch!r}; expected one of {sorted(ARCHS)}")
    try:
        import torch  # type: ignore[import-not-found]  # noqa: F401
        import torchvision  # type: ignore[import-not-found]
    except ImportError as err:
        raise WeightsError(
            f"exporting torchvision weights needs torch and torchvision ({err.name} is not "
            "installed). On a machine with internet run `pip install torch torchvision` and this "
            f"command again, then copy {os.fspath(out)} here; gp_jax itself never needs torch."
        ) from None
    try:
        model = getattr(torchvision.models, arch)(weights=TORCHVISION_WEIGHTS)
    except Exception as err:
        raise WeightsError(
            f"could not get torchvision's {arch} {TORCHVISION_WEIGHTS} weights "
            f"({type(err).__name__}: {err}); the first download needs internet"
        ) from err
    from safetensors.numpy import save_file

    state = {k: v.detach().cpu().numpy().copy() for k, v in model.state_dict().items()}
    save_file(state, os.fspath(out), metadata={"arch": arch, "weights": TORCHVISION_WEIGHTS})


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m gp_jax.model.weights", description=__doc__.split("\n")[0]
    )
    sub = parser.add_subparsers(dest="command", required=True)
    exp = sub.add_parser("export", help="export torchvision ImageNet weights to .safetensors")
    exp.add_argument("--arch", required=True, choices=["resnet18", "resnet34", "resnet50"])
    exp.add_argument("--out", required=True, help="output .safetensors file")
    args = parser.parse_args(argv)
    try:
        export_torchvision(args.arch, args.out)
    except WeightsError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} ({args.arch}, torchvision {TORCHVISION_WEIGHTS})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
