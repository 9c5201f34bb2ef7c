"""Predictor: restore a checkpoint and predict which propositions hold in an image.

The checkpoint alone is enough: the metadata written by :func:`gp_jax.train.fit` holds the
config (hence the network), the proposition/predicate/object lists and the index arrays.

```python
from gp_jax.infer import Predictor
pred = Predictor.restore("runs/20bn/checkpoints")
probs = pred.predict(image, {"hand": [10, 20, 80, 120], "a": [50, 40, 200, 180]})
# {"in(a, hand)": 0.93, "visible(a)": 0.99, ...}
```

Boxes are checked and clipped to the image as the build does for the records
(:mod:`gp_jax.data.boxes`: a box with x2 < x1 or beyond float32's range is refused), and
images of any size are resized and padded exactly as the training pipeline did
(`gp_jax.data.images.prepare_frame`), boxes included, to the frame size the checkpoint's
metadata holds (``"input": {"height", "width", "target_height"}``, from ``config.input``;
checkpoints written before that hold 20BN's ``"data"`` or Gridworld's ``"image_size"``).

Propositions about an object that has no box (left out of ``boxes``) are **left out** of
``predict``'s dict; :meth:`Predictor.predict_batch` returns ``NaN`` for them. Images of
one shape are compiled once; each new image size compiles again.

Calibration: a checkpoint whose metadata holds ``"temperatures"`` (``{predicate: T}``, fitted
on the validation split after training, :mod:`gp_jax.calibration`) predicts
``sigmoid(logit / T)``, or ``sigmoid(logit / T + b)`` when it also holds ``"biases"``
(``{predicate: b}``, Platt scaling); one without them predicts uncalibrated
``sigmoid(logit)`` (:attr:`Predictor.calibrated` says which).

States: :meth:`Predictor.predict_state` decodes the most likely state that obeys the
domain's axioms (:func:`gp_jax.pddl.consistent.most_likely_state`), with the literals the
boxes decide for sure as evidence (the checkpoint's ``"box_evidence"`` spec, when it has
one). The domain is the checkpoint's own (its ``"pddl"`` text and ``"label_rule"``,
:mod:`gp_jax.pddl.stored`).

Command line: ``python -m gp_jax.infer --checkpoint DIR --image F --boxes JSON`` prints a
table sorted by probability; JSON is a file (or an inline object) mapping object names
to ``[x1, y1, x2, y2]`` pixels. ``--state`` prints the decoded state instead.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from gp_jax import calibration, train
from gp_jax import checkpoint as ckpt_lib
from gp_jax import model as model_lib
from gp_jax.data.boxes import check_box, frame_boxes
from gp_jax.data.images import prepare_frame
from gp_jax.pddl import Pddl, PddlError
from gp_jax.pddl import stored as stored_pddl
from gp_jax.pddl.combos import Layout

__all__ = ["Predictor", "input_size", "load_boxes", "load_image", "main"]


@functools.partial(jax.jit, static_argnames=("net", "layout"))
def _forward(variables, images, boxes, present, inverse_temperature, bias, *, net, layout):
    """uint8 [B, H, W, 3], [B, O, 4], [B, O], float [N], float [N] -> probabilities [B, N],
    NaN where invalid; ``sigmoid(logit / T + b)`` with ``inverse_temperature`` = 1 / T and
    ``bias`` = b of each proposition.

    Module-level with hashable static parts, so predictors of equal models share the code.
    """
    logits, valid, _ = model_lib.proposition_logits(net, variables, images, boxes, present, layout)
    return jnp.where(valid, jax.nn.sigmoid(logits * inverse_temperature + bias), jnp.nan)


def input_size(metadata: Mapping[str, Any]) -> dict[str, Any] | None:
    """The training frames' size ``{"height", "width", "target_height"}`` of a checkpoint's
    metadata, None when it names none (images are then used as they come).

    Reads ``input`` (written by :func:`gp_jax.train.checkpoint_metadata` from
    ``config.input``) and, for checkpoints written before it, 20BN's ``data`` and
    Gridworld's ``image_size`` (square frames, no target height).
    """
    size = metadata.get("input")
    if size is None and isinstance(metadata.get("data"), Mapping):
        size = metadata["data"]
    if size is None and metadata.get("image_size") is not None:
        side = int(metadata["image_size"])
        size = {"height": side, "width": side, "target_height": None}
    if size is None:
        return None
    if not (isinstance(size, Mapping) and {"height", "width"} <= set(size)):
        raise ValueError(
            f"metadata 'input': expected {{'height', 'width', 'target_height'?}}, got {size}"
        )
    return {
        "height": int(size["height"]),
        "width": int(size["width"]),
        "target_height": int(size.get("target_height") or 0) or None,
    }


class Predictor:
    """A restored predicate classifier.

    Attributes:
      layout: the domain's :class:`gp_jax.pddl.combos.Layout` (propositions, objects, ...).
      metadata: the checkpoint's metadata dict.
      variables: the model variables (params, batch_stats).
      input_size: the training frames' size (:func:`input_size`), None = images as given.
      temperatures: ``float [P]`` per predicate (the metadata's ``"temperatures"``), None for
        an uncalibrated checkpoint; ``calibrated`` says whether there are some.
      biases: ``float [P]`` per predicate (the metadata's ``"biases"``, beside the
        temperatures), None for none.
    """

    def __init__(
        self,
        net: Any,
        variables: Mapping[str, Any],
        layout: Layout,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        self.net = net
        self.variables = dict(variables)
        self.layout = layout
        self.metadata = dict(metadata or {})
        self.input_size = input_size(self.metadata)
        self._object_index = {o: i for i, o in enumerate(layout.objects)}
        self.temperatures = calibration.temperatures_from_metadata(
            self.metadata, layout.predicates, "checkpoint metadata"
        )
        self.biases = calibration.biases_from_metadata(
            self.metadata, layout.predicates, "checkpoint metadata"
        )
        self._pddl: Pddl | None = None

    @property
    def calibrated(self) -> bool:
        """Whether the probabilities are temperature-scaled (the checkpoint has temperatures)."""
        return self.temperatures is not None

    def inverse_temperature(self, layout: Layout | None = None) -> np.ndarray:
        """``float32 [N]`` 1 / T of each proposition of ``layout`` (default all; ones when
        uncalibrated): the probabilities are ``sigmoid(logit * inverse_temperature)``."""
        layout = self.layout if layout is None else layout
        if self.temperatures is None:
            return np.ones(layout.num_propositions, np.float32)
        return (1.0 / self.temperatures[np.asarray(layout.prop_predicate)]).astype(np.float32)

    def bias(self, layout: Layout | None = None) -> np.ndarray:
        """``float32 [N]`` b of each proposition of ``layout`` (default all; zeros without
        biases): the probabilities are ``sigmoid(logit * inverse_temperature + bias)``."""
        layout = self.layout if layout is None else layout
        if self.biases is None:
            return np.zeros(layout.num_propositions, np.float32)
        return self.biases[np.asarray(layout.prop_predicate)].astype(np.float32)

    @property
    def pddl(self) -> Pddl:
        """The checkpoint's own domain (its stored PDDL text and label rule).

        Raises:
          ValueError: a checkpoint written before checkpoints stored their domain.
        """
        if self._pddl is None:
            self._pddl = stored_pddl.pddl_from_metadata(
                self.metadata, self.layout.propositions, "checkpoint metadata"
            )
        return self._pddl

    @classmethod
    def restore(
        cls, ckpt_dir: str | os.PathLike[str], step: int | None = None, dtype: str | None = None
    ) -> Predictor:
        """Rebuilds the model from the checkpoint's metadata and loads its variables.

        Args:
          ckpt_dir: the checkpoint folder (``WORKDIR/checkpoints``) or a fit workdir.
          step: a checkpoint step (epoch); default the latest.
          dtype: the compute dtype to predict in ("float32" | "bfloat16"); default the one
            trained in (``metadata["dtype"]``; float32 for checkpoints without it). The
            parameters are float32 whichever dtype trained them.

        Raises:
          CheckpointError: no checkpoint there; ValueError: metadata without a layout/config.
        """
        ckpt_dir = os.fspath(ckpt_dir)
        if not os.path.isdir(ckpt_dir):
            what = "is not a folder" if os.path.exists(ckpt_dir) else "does not exist"
            raise ckpt_lib.CheckpointError(f"checkpoint folder {ckpt_dir} {what}")
        with ckpt_lib.Checkpointer(
            ckpt_lib.checkpoint_dir(ckpt_dir), max_to_keep=None, create=False
        ) as ckpt:
            step = step if step is not None else ckpt.latest_step()
            if step is None:
                raise ckpt_lib.CheckpointError(f"no checkpoint in {ckpt.directory}")
            meta = ckpt.restore_metadata(step)
            where = f"{ckpt.directory}/{step}/metadata"
            if "config" not in meta:
                raise ValueError(f"{where}: no 'config' entry (not written by gp_jax.train.fit?)")
            config = ml_collections.ConfigDict(meta["config"])
            layout = Layout.from_json(meta, where=where)
            with config.unlocked():
                config.dtype = dtype or str(meta.get("dtype") or config.get("dtype", "float32"))
                norm = meta.get("normalization")
                if norm:  # frames normalised as in training (ImageNet's before it was recorded)
                    config.model.pixel_mean = tuple(float(v) for v in norm["mean"])
                    config.model.pixel_std = tuple(float(v) for v in norm["std"])
            net = train.build_net(config, layout)
            template = train.restore_template(
                config, layout, int(meta.get("steps_per_epoch", 1)), net
            )
            state, _ = ckpt.restore(template, step)
        return cls(net, state.variables, layout, meta)

    def _boxes_array(self, boxes: Mapping[str, Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
        o = len(self.layout.objects)
        arr = np.zeros((o, 4), np.float32)
        present = np.zeros((o,), bool)
        for name, box in boxes.items():
            if name not in self._object_index:
                raise ValueError(
                    f"boxes: unknown object {name!r}; the model knows {list(self.layout.objects)}"
                )
            arr[self._object_index[name]] = check_box(box, f"boxes[{name!r}]")
            present[self._object_index[name]] = True
        return arr, present

    def predict_batch(
        self,
        images: np.ndarray,
        boxes: Sequence[Mapping[str, Sequence[float]]] | np.ndarray,
        present: np.ndarray | None = None,
        layout: Layout | None = None,
    ) -> np.ndarray:
        """Probabilities of every proposition for many images at once.

        Boxes are checked and clipped to the image as the build does (:meth:`prepare`),
        images resized and padded as in training (boxes scaled alike, zero where absent;
        :attr:`input_size`), so any camera size works and compiles once.

        Args:
          images: ``[B, H, W, 3]`` uint8 RGB.
          boxes: B dicts ``{object: [x1, y1, x2, y2]}``, or ``[B, O, 4]`` float pixels in
            ``layout.objects`` order (then ``present [B, O]`` bool, default all present).
          layout: only these propositions, over only their combinations (a
            ``self.layout.select(...)``: less work, the same probabilities); default all.

        Returns:
          ``[B, N]`` float32 probabilities (N of ``layout``); NaN for propositions naming an
          absent object.

        Raises:
          ValueError (:class:`gp_jax.data.boxes.BoxError` for a box): images or boxes that
            are not as above, an empty image, an unknown object, a box that is not finite
            as float32 or has x2 < x1 or y2 < y1.
        """
        images = np.asarray(images)
        if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
            raise ValueError(
                f"images: expected uint8 [B, H, W, 3], got {images.dtype} {images.shape}"
            )
        if images.shape[1] == 0 or images.shape[2] == 0:
            raise ValueError(
                f"images: {images.shape[2]} x {images.shape[1]} pixels, expected a non-empty image"
            )
        if isinstance(boxes, np.ndarray):
            o = len(self.layout.objects)
            if boxes.shape != (images.shape[0], o, 4) or boxes.dtype.kind not in "iuf":
                raise ValueError(
                    f"boxes: expected numbers [{images.shape[0]}, {o}, 4], got {boxes.dtype} "
                    f"{boxes.shape}"
                )
            pres = np.ones(boxes.shape[:2], bool) if present is None else np.asarray(present, bool)
            if pres.shape != boxes.shape[:2]:
                raise ValueError(f"present: expected [{images.shape[0]}, {o}], got {pres.shape}")
            for b, i in zip(*np.nonzero(pres), strict=True):
                check_box(boxes[b, i], f"boxes[{b}, {i}] ({self.layout.objects[i]})")
            # absent rows may hold anything: zero before the cast
            box_arr = np.where(pres[..., None], boxes, 0).astype(np.float32)
        else:
            if len(boxes) != images.shape[0]:
                raise ValueError(f"boxes: {len(boxes)} dicts for {images.shape[0]} images")
            pairs = [self._boxes_array(b) for b in boxes]
            box_arr = np.stack([p[0] for p in pairs])
            pres = np.stack([p[1] for p in pairs])
        images, box_arr = self.prepare(images, box_arr, pres)
        layout = self.layout if layout is None else layout
        return np.asarray(
            _forward(
                self.variables, images, box_arr, pres, self.inverse_temperature(layout),
                self.bias(layout), net=self.net, layout=layout,
            )
        )  # fmt: skip

    def prepare(
        self, images: np.ndarray, boxes: np.ndarray, present: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The training pipeline's view of raw frames: uint8 [B, H, W, 3], boxes [B, O, 4]
        in pixels of ``images`` (checked, :func:`gp_jax.data.boxes.check_box`), present
        [B, O] -> the boxes clipped to the frames and zero where absent, as the records hold
        them (:func:`gp_jax.data.boxes.frame_boxes`), then frames and boxes resized and
        padded to :attr:`input_size` as the pipeline does (not resized without one)."""
        boxes = frame_boxes(boxes, present, images.shape[2], images.shape[1])
        if self.input_size is None:
            return images, boxes
        size = self.input_size
        out = [
            prepare_frame(im, bx, pr, size["height"], size["width"], size["target_height"])
            for im, bx, pr in zip(images, boxes, present, strict=True)
        ]
        return np.stack([o[0] for o in out]), np.stack([o[1] for o in out])

    def predict(self, image: np.ndarray, boxes: Mapping[str, Sequence[float]]) -> dict[str, float]:
        """``{proposition: probability}`` for one uint8 ``[H, W, 3]`` image.

        Objects missing from ``boxes`` are absent; propositions about them are left out.
        """
        image = np.asarray(image)
        if image.ndim != 3:
            raise ValueError(f"image: expected uint8 [H, W, 3], got shape {image.shape}")
        probs = self.predict_batch(image[None], [boxes])[0]
        return {
            prop: float(p)
            for prop, p in zip(self.layout.propositions, probs, strict=True)
            if not np.isnan(p)
        }

    def box_evidence(self, boxes: np.ndarray, present: np.ndarray) -> np.ndarray | None:
        """``bool [2, N]`` (true | false) literals that ``boxes [O, 4]`` / ``present [O]``
        decide for sure under the checkpoint's ``"box_evidence"`` spec; None without one."""
        spec = self.metadata.get("box_evidence")
        if not spec:
            return None
        from gp_jax.pddl import evidence as evidence_lib

        return evidence_lib.box_evidence(
            self.pddl,
            evidence_lib.BoxEvidence.from_dict(spec),
            self.layout.objects,
            np.asarray(boxes, np.float64),
            np.asarray(present, bool),
        )

    def decode_state(
        self, image: np.ndarray, boxes: Mapping[str, Sequence[float]]
    ) -> tuple[np.ndarray, np.ndarray]:
        """The decoded state of one uint8 ``[H, W, 3]`` image: ``(state bool [N], probs
        float [N])`` in ``layout.propositions`` order, ``probs`` NaN for propositions about
        objects without a box (the decoder chooses them freely). See :meth:`predict_state`."""
        from gp_jax.pddl import consistent

        image = np.asarray(image)
        if image.ndim != 3:
            raise ValueError(f"image: expected uint8 [H, W, 3], got shape {image.shape}")
        box_arr, present = self._boxes_array(boxes)
        # the evidence sees the boxes the records hold: clipped to the frame
        box_arr = frame_boxes(box_arr, present, image.shape[1], image.shape[0])
        probs = self.predict_batch(image[None], box_arr[None], present[None])[0]
        probs = probs.astype(np.float64)
        state = consistent.most_likely_state(
            self.pddl, probs, evidence=self.box_evidence(box_arr, present)
        )
        return np.asarray(state, bool), probs

    def predict_state(
        self, image: np.ndarray, boxes: Mapping[str, Sequence[float]]
    ) -> dict[str, bool]:
        """The most likely state of one uint8 ``[H, W, 3]`` image that obeys the domain's
        axioms: ``{proposition: holds}``.

        The probabilities are :meth:`predict`'s (calibrated when the checkpoint is); the
        decoder maximises their joint likelihood over the states that satisfy every ground
        axiom clause of the checkpoint's domain and the box evidence (boxes in the pixels
        of ``image``). Propositions about objects missing from ``boxes`` are left out, as
        in :meth:`predict`.

        Raises:
          ValueError: the checkpoint stores no domain; InconsistentEvidence: the box
            evidence contradicts the axioms.
        """
        state, probs = self.decode_state(image, boxes)
        return {
            prop: bool(s)
            for prop, s, p in zip(self.layout.propositions, state, probs, strict=True)
            if not np.isnan(p)
        }


#: Pillow modes of 16 bits per pixel (grey): scaled to 8 bits as Pillow reads 16-bit RGB.
_GREY16 = ("I;16", "I;16L", "I;16B", "I;16N")


def load_image(path: str | os.PathLike[str]) -> np.ndarray:
    """uint8 ``[H, W, 3]`` RGB of an image file; ValueError naming the file otherwise.

    8-bit images of any mode become RGB as Pillow converts them (palette, grey, 1-bit,
    CMYK; an alpha channel is dropped); 16-bit grey keeps its high byte, as Pillow reads
    16-bit RGB. 32-bit integer and float pixels (modes ``I`` of TIFF and ``F``) have no
    range to scale from: refused, as are images past Pillow's decompression-bomb limit.
    Pixels are as stored: EXIF orientation is not applied (boxes are in the stored pixels,
    as in video frames); an animation gives its first frame.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            mode = im.mode
            # PNG holds at most 16 bits; Pillow before 10.4 opened 16-bit grey PNGs as I
            if mode in _GREY16 or (mode == "I" and im.format == "PNG"):
                grey = (np.asarray(im).astype(np.uint16) >> 8).astype(np.uint8)
                return np.repeat(grey[..., None], 3, axis=-1)
            if mode in ("I", "F"):
                kind = "32-bit integer" if mode == "I" else "floating-point"
                raise ValueError(
                    f"{path}: {kind} pixels (mode {mode}) have no fixed range to read as "
                    "8-bit RGB; save the image with 8 (or 16) bits per channel"
                )
            try:
                return np.asarray(im.convert("RGB"), np.uint8)
            except ValueError as e:  # Pillow's "conversion not supported"
                raise ValueError(f"{path}: cannot read mode {mode} as RGB ({e})") from None
    except FileNotFoundError:
        raise ValueError(f"{path}: image file not found") from None
    except Image.DecompressionBombError as e:
        raise ValueError(f"{path}: image too large ({e})") from None
    except (UnidentifiedImageError, OSError) as e:
        raise ValueError(f"{path}: not a readable image ({e})") from None


def load_boxes(spec: str) -> dict[str, list[float]]:
    """Boxes from a JSON file path (or an inline JSON object): ``{object: [x1, y1, x2, y2]}``,
    each box as :func:`gp_jax.data.boxes.check_box` accepts it; ValueError naming the file
    (or ``--boxes``) otherwise."""
    if os.path.exists(spec):
        where = spec
        try:
            with open(spec, encoding="utf-8-sig") as f:
                text = f.read()
        except (OSError, UnicodeDecodeError) as e:
            raise ValueError(f"{spec}: cannot read boxes file ({e})") from None
    elif spec.lstrip().startswith("{"):
        where, text = "--boxes", spec
    else:
        raise ValueError(f"{spec}: boxes file not found (expected a JSON file or an inline object)")
    try:  # integers as floats: no digit limit, and a huge one is an infinite coordinate
        data = json.loads(text, parse_int=float, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as e:
        raise ValueError(f"{where}:{e.lineno}:{e.colno}: invalid JSON: {e.msg}") from None
    except RecursionError:
        raise ValueError(f"{where}: JSON nested too deeply (expected {{object: box}})") from None
    except _DuplicateKey as e:
        raise ValueError(f"{where}: key {e.args[0]!r} appears twice in one object") from None
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a JSON object {{object: [x1, y1, x2, y2]}}")
    return {
        str(name): list(check_box(box, f"{where}: box of {name!r}")) for name, box in data.items()
    }


class _DuplicateKey(Exception):
    """A JSON object with one key twice (its name the argument)."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object's dict, refusing a key given twice (json would keep the last)."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def format_predictions(probs: Mapping[str, float]) -> str:
    """A Markdown table of ``{proposition: probability}``, most probable first."""
    rows = sorted(probs.items(), key=lambda kv: (-kv[1], kv[0]))
    width = max([len("proposition"), *(len(k) for k in probs)])
    lines = [
        f"| {'proposition':<{width}} | probability | holds |",
        f"| {'-' * width} | ---: | :---: |",
    ]
    lines += [f"| {k:<{width}} | {v:.4f} | {'yes' if v > 0.5 else 'no'} |" for k, v in rows]
    return "\n".join(lines)


def format_state(state: Mapping[str, bool]) -> str:
    """A Markdown table of a decoded state ``{proposition: holds}``, true ones first."""
    rows = sorted(state.items(), key=lambda kv: (not kv[1], kv[0]))
    width = max([len("proposition"), *(len(k) for k in state)])
    lines = [f"| {'proposition':<{width}} | holds |", f"| {'-' * width} | :---: |"]
    lines += [f"| {k:<{width}} | {'yes' if v else 'no'} |" for k, v in rows]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gp_jax.infer --checkpoint DIR --image F --boxes JSON``."""
    parser = argparse.ArgumentParser(
        prog="python -m gp_jax.infer",
        description="Predict which propositions hold in an image, from a gp_jax checkpoint.",
    )
    parser.add_argument("--checkpoint", required=True, help="checkpoint folder (or fit workdir)")
    parser.add_argument("--step", type=int, default=None, help="checkpoint step (default latest)")
    parser.add_argument(
        "--dtype",
        choices=model_lib.DTYPES,
        default=None,
        help="compute dtype (default: the one the checkpoint was trained in)",
    )
    parser.add_argument("--image", required=True, help="image file (JPEG, PNG, ...)")
    parser.add_argument(
        "--boxes", required=True, help='JSON file or inline object {"obj": [x1, y1, x2, y2]}'
    )
    parser.add_argument(
        "--state",
        action="store_true",
        help="print the most likely state that obeys the domain's axioms instead",
    )
    args = parser.parse_args(argv)
    try:
        image = load_image(args.image)
        boxes = load_boxes(args.boxes)
        predictor = Predictor.restore(args.checkpoint, args.step, args.dtype)
        if args.state:
            state = predictor.predict_state(image, boxes)
        else:
            probs = predictor.predict(image, boxes)
    except (ValueError, PddlError, ckpt_lib.CheckpointError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not predictor.metadata.get("backbone_weights_loaded", True):
        print(
            "note: this checkpoint was trained without pretrained backbone weights", file=sys.stderr
        )
    if not predictor.calibrated:
        print(
            "note: this checkpoint has no temperatures: probabilities uncalibrated", file=sys.stderr
        )
    if not (state if args.state else probs):
        print(
            f"note: no proposition has a box for each of its objects (boxes for: "
            f"{', '.join(boxes) or 'none'}; objects: {', '.join(predictor.layout.objects)})",
            file=sys.stderr,
        )
    print(format_state(state) if args.state else format_predictions(probs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
