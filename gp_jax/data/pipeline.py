"""grain input pipeline: records -> static-shape batches for the jit-compiled step.

Per example and epoch, one pre and one post keyframe are drawn (uniformly or skewed,
`TRAIN_FRAMES`) with a generator seeded by (the epoch's key, example index), so an epoch is
the same whatever the worker count; the order is shuffled per epoch with a seed derived
from the epoch's key. The key is derived
from (seed, epoch) here and nowhere else; epoch None is a fixed view (evaluation) keyed by
the seed alone, whose frames `PipelineConfig.eval_frames` chooses (`EVAL_FRAMES`). Frames are JPEG-decoded, optionally resized to a target height (boxes
scaled alike) and zero-padded to a fixed [H, W] (`gp_jax.data.images.prepare_frame`, which
inference applies too). The last batch is padded to the batch size with `mask` 0.

Batch (B batch, O objects, N propositions):

    images   uint8   [B, 2, H, W, 3]   (pre, post) keyframe
    boxes    float32 [B, 2, O, 4]      x1 y1 x2 y2 in pixels of the padded image
    present  bool    [B, 2, O]
    labels   bool    [B, 2, 2, N]      (pre | post, pos | neg, N)
    state    bool    [B, 2, N]         only when the records hold full states
    mask     float32 [B]               1 real example, 0 padding

Normalisation happens inside the jitted step (`gp_jax.model.normalize_images`).
"""

from __future__ import annotations

import dataclasses
import math
import queue
import threading
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from gp_jax.data.images import decode_jpeg, prepare_frame

#: How a fixed view (epoch None: validation, test) picks its keyframes. A record keeps up
#: to K pre keyframes (the earliest) and K post keyframes (the latest), each phase in time
#: order (`gp_jax.data.keyframes`), so index 0 of each phase is its earliest stored frame.
#:   first:  pre 0 and post 0, one pair per record. The original evaluates the first pre
#:           keyframe and the earliest post keyframe after the action; our post frames are
#:           the latest K, so post 0 is the earliest we *stored*, the closest we can give.
#:   all:    the pairs (pre k, post k) for k < min(K_pre, K_post), each its own example
#:           (frames past the shorter phase's count are left out).
#:   random: one seeded random pre and post frame per record, as training draws them.
EVAL_FRAMES = ("first", "all", "random")

#: How training (and eval_frames "random") draws one pre and one post keyframe per record:
#:   uniform: every stored keyframe of the phase equally likely.
#:   skewed:  the original code's cosine draw (`skewed_weights`), peaking a third of the way
#:            into the pre window and two thirds of the way into the post window.
TRAIN_FRAMES = ("uniform", "skewed")
#: Where the skewed draw peaks in the pre window (the post window's peak is its mirror).
SKEW_PEAK = 1 / 3


def skewed_weights(n: int, reverse: bool = False, peak: float = SKEW_PEAK) -> np.ndarray:
    """``[n]`` probabilities of the skewed keyframe draw over a window of n frames.

    Frame i sits at t = i / n of the window; its weight is ``cos(pi/2 * (t - peak) /
    (1 - peak))``, normalised to sum to 1: highest at t = peak, falling to cos(pi/4) at
    the window's start and towards 0 at its end (t = 1), so every frame stays possible.
    ``reverse`` mirrors it (frame i weighs what frame n - 1 - i weighs unmirrored): the
    post window, whose peak is then two thirds in, nearer the action's end.
    """
    if n < 1:
        raise ValueError(f"skewed_weights: a window needs at least one frame, got n={n}")
    t = np.arange(n, dtype=np.float64) / n
    w = np.cos(0.5 * np.pi * (t - peak) / (1.0 - peak))
    w = w[::-1] if reverse else w
    return w / w.sum()


def draw_keyframes(
    rng: np.random.Generator, num_pre: int, num_post: int, mode: str = "uniform"
) -> tuple[int, int]:
    """One (pre, post) keyframe index pair drawn with ``rng`` under ``mode`` (`TRAIN_FRAMES`)."""
    if mode == "uniform":
        return int(rng.integers(num_pre)), int(rng.integers(num_post))
    if mode == "skewed":
        return (
            int(rng.choice(num_pre, p=skewed_weights(num_pre))),
            int(rng.choice(num_post, p=skewed_weights(num_post, reverse=True))),
        )
    raise ValueError(f"train_frames: expected one of {TRAIN_FRAMES}, got {mode!r}")


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """Settings of the input pipeline.

    Attributes:
      batch_size: B.
      height, width: static padded image size H, W (20BN's frames: 240 high, <= 494 wide).
      target_height: resize every frame to this height first (None: keep the size).
      seed: base seed of the shuffling and keyframe draws.
      shuffle: shuffle the order every epoch (off for evaluation).
      num_workers: grain worker processes (0: decode in this process).
      with_state: emit `state` (None: when the records have it).
      eval_frames: the keyframes of a fixed view (epoch None), one of `EVAL_FRAMES`.
      train_frames: how an epoch's keyframes are drawn, one of `TRAIN_FRAMES`.
      shard_index, shard_count: yield only shard ``shard_index``'s rows of every batch
        (``batch_size / shard_count`` of them; `gp_jax.train.distributed.process_shard`):
        each process of a multi-process run reads its own part, and the shards' rows of
        batch i together are the rows of batch i of the unsharded epoch.
      eval_batch_size: the batch size of `evaluation`'s view (0: ``batch_size``).
    """

    batch_size: int = 32
    height: int = 240
    width: int = 496
    target_height: int | None = None
    seed: int = 0
    shuffle: bool = True
    num_workers: int = 0
    with_state: bool | None = None
    eval_frames: str = "first"
    train_frames: str = "uniform"
    shard_index: int = 0
    shard_count: int = 1
    eval_batch_size: int = 0

    def __post_init__(self) -> None:
        if self.eval_frames not in EVAL_FRAMES:
            raise ValueError(
                f"eval_frames: expected one of {EVAL_FRAMES}, got {self.eval_frames!r}"
            )
        if self.train_frames not in TRAIN_FRAMES:
            raise ValueError(
                f"train_frames: expected one of {TRAIN_FRAMES}, got {self.train_frames!r}"
            )
        if not 0 <= self.shard_index < self.shard_count:
            raise ValueError(f"shard_index {self.shard_index} is not in 0..{self.shard_count - 1}")
        if self.batch_size % self.shard_count:
            raise ValueError(
                f"batch_size {self.batch_size} does not split into {self.shard_count} shards "
                f"(processes); use a multiple of {self.shard_count}"
            )

    def evaluation(self) -> PipelineConfig:
        """The settings of a fixed view (validation, test): batches of ``eval_batch_size``,
        in order."""
        return dataclasses.replace(
            self, batch_size=self.eval_batch_size or self.batch_size, shuffle=False
        )


def num_batches(num_examples: int, batch_size: int) -> int:
    """Batches per epoch (the last one padded)."""
    return math.ceil(num_examples / batch_size)


def eval_batch_size(config: Any) -> int:
    """The evaluation batch size: ``config.data.eval_batch_size``, 0 meaning ``batch_size``."""
    return int(config.data.eval_batch_size) or int(config.batch_size)


def from_config(
    config: Any,
    batch_size: int | None = None,
    *,
    shuffle: bool = True,
    with_state: bool | None = None,
) -> PipelineConfig:
    """The pipeline settings of an experiment config: ``config.input`` (frame size),
    ``config.seed`` and ``config.data`` (``num_workers``, ``eval_frames``, ``train_frames``,
    ``eval_batch_size``; ``configs/base.py``); ``batch_size`` default ``config.batch_size``.
    Every key is required: a config without one is not of the schema. Read once per run:
    `PipelineConfig.evaluation` is the view of the validation and test splits."""
    size = config.input
    return PipelineConfig(
        batch_size=int(config.batch_size if batch_size is None else batch_size),
        height=int(size.height),
        width=int(size.width),
        target_height=int(size.target_height) or None,
        seed=int(config.seed),
        shuffle=bool(shuffle),
        num_workers=int(config.data.num_workers),
        with_state=with_state,
        eval_frames=str(config.data.eval_frames),
        train_frames=str(config.data.train_frames),
        eval_batch_size=eval_batch_size(config),
    )


def phase_view(
    ex: Mapping[str, Any], phase: str, k: int, cfg: PipelineConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keyframe ``k`` of ``phase`` ("pre" | "post") of a record as the network sees it:
    uint8 [H, W, 3], boxes float32 [O, 4] (zero where absent), present bool [O]."""
    present = np.asarray(ex[f"{phase}_present"][k], bool)
    image, boxes = prepare_frame(
        decode_jpeg(ex[f"{phase}_frames"][k]),
        np.asarray(ex[f"{phase}_boxes"][k], np.float32),
        present,
        cfg.height,
        cfg.width,
        cfg.target_height,
    )
    return image, boxes, present


def sample_example(
    ex: Mapping[str, Any],
    rng: np.random.Generator | None,
    cfg: PipelineConfig,
    with_state: bool,
    frames: tuple[int, int] | None = None,
) -> dict[str, np.ndarray]:
    """One batch row of a record: keyframes ``frames`` (pre, post), or drawn with ``rng``
    (`draw_keyframes`, ``cfg.train_frames``) when None."""
    if frames is None:
        frames = draw_keyframes(
            rng, len(ex["pre_frames"]), len(ex["post_frames"]), cfg.train_frames
        )
    kpre, kpost = frames
    pre = phase_view(ex, "pre", kpre, cfg)
    post = phase_view(ex, "post", kpost, cfg)
    row = {
        "images": np.stack([pre[0], post[0]]),
        "boxes": np.stack([pre[1], post[1]]),
        "present": np.stack([pre[2], post[2]]),
        "labels": np.asarray(ex["labels"], bool),
        "mask": np.float32(1.0),
    }
    if with_state:
        row["state"] = np.asarray(ex["state"], bool)
    return row


class _Load:
    """index -> batch row; a picklable callable for grain workers.

    ``frames``: "random" draws the keyframes; "first" takes index 0 of each phase; an
    ``[M, 2]`` array maps each index to (record, k) and takes the pair (pre k, post k).
    Index -1 is a padding row: zeros, ``mask`` 0 (as `_Collate` pads).
    """

    def __init__(
        self,
        source: Sequence,
        cfg: PipelineConfig,
        key: int,
        with_state: bool,
        frames: str | np.ndarray = "random",
    ):
        self.source, self.cfg, self.key, self.with_state = source, cfg, key, with_state
        self.frames = frames

    def __call__(self, index: int) -> dict[str, np.ndarray]:
        if index < 0:
            row = sample_example(self.source[0], None, self.cfg, self.with_state, (0, 0))
            return {k: np.zeros_like(v) for k, v in row.items()}
        record, frames = int(index), None
        if isinstance(self.frames, np.ndarray):
            record, k = (int(v) for v in self.frames[record])
            frames = (k, k)
        elif self.frames == "first":
            frames = (0, 0)
        # (key, 0, index): the 0 keeps the draws of runs made before the key was derived here
        rng = np.random.default_rng((self.key, 0, record))
        return sample_example(self.source[record], rng, self.cfg, self.with_state, frames)


class _Collate:
    """Stacks rows into a batch, padding a short last batch with zero rows (mask 0)."""

    def __init__(self, batch_size: int):
        self.batch_size = batch_size

    def __call__(self, rows: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        out = {}
        for key in rows[0]:
            x = np.stack([np.asarray(r[key]) for r in rows])
            pad = self.batch_size - x.shape[0]
            if pad:
                x = np.concatenate([x, np.zeros((pad, *x.shape[1:]), x.dtype)])
            out[key] = x
        return out


def epoch_key(seed: int, epoch: int | None) -> int:
    """The key of one epoch's draws (order, keyframes): derived from (seed, epoch); for
    epoch None (a fixed view, e.g. evaluation) the seed itself."""
    if epoch is None:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(epoch)]).generate_state(1)[0])


def _shuffle_seed(key: int) -> int:
    return int(np.random.SeedSequence((key, 0, 0x5EED)).generate_state(1)[0])


def _source_has_state(source: Sequence) -> bool:
    return len(source) > 0 and "state" in source[0]


def all_frame_pairs(source: Sequence) -> np.ndarray:
    """``[M, 2]`` int64 (record, k) of eval_frames "all": k < min(K_pre, K_post) per record.

    Reads every record once (its frame counts; nothing is decoded)."""
    pairs = [
        (i, k)
        for i in range(len(source))
        for k in range(min(len(source[i]["pre_frames"]), len(source[i]["post_frames"])))
    ]
    return np.asarray(pairs, np.int64).reshape(-1, 2)


def _shard_positions(order: Sequence[int], n: int, cfg: PipelineConfig) -> np.ndarray:
    """This shard's element indices of an epoch whose order is ``order`` (n elements).

    The order is padded with -1 (padding rows) to whole batches, then every
    ``shard_count``-th position is taken, from ``shard_index`` on (grain's sharding by
    process): every shard gets the same number of batches, and shard s's batch i holds
    rows of the unsharded batch i only.
    """
    total = num_batches(n, cfg.batch_size) * cfg.batch_size
    positions = np.full((total,), -1, np.int64)
    positions[:n] = [order[i] for i in range(n)]
    return positions[cfg.shard_index :: cfg.shard_count]


def epoch_dataset(source: Sequence, epoch: int | None, cfg: PipelineConfig):
    """A grain dataset of the batches of one epoch (`num_batches(len(source), B)` of them).

    Args:
      source: random-access examples (`records.open_split(...)` or any sequence of dicts).
      epoch: the epoch (0-based); with `cfg.seed` it fixes the order and the keyframes
        drawn (`epoch_key`). None: a fixed view, the same every time, with the keyframes of
        `cfg.eval_frames` (for "all" one example per frame pair, not per record).
    """
    import grain

    if len(source) == 0:
        raise ValueError("epoch_dataset: the source is empty")
    with_state = _source_has_state(source) if cfg.with_state is None else cfg.with_state
    key = epoch_key(cfg.seed, epoch)
    frames: str | np.ndarray = "random" if epoch is not None else cfg.eval_frames
    if isinstance(frames, str) and frames == "all":
        frames = all_frame_pairs(source)
    n = len(frames) if isinstance(frames, np.ndarray) else len(source)
    ds = grain.MapDataset.range(n)
    if cfg.shuffle:
        ds = ds.shuffle(seed=_shuffle_seed(key))
    batch_size = cfg.batch_size // cfg.shard_count
    if cfg.shard_count > 1:
        ds = grain.MapDataset.source(_shard_positions(ds, n, cfg))
    ds = ds.map(_Load(source, cfg, key, with_state, frames))
    ds = ds.batch(batch_size, drop_remainder=False, batch_fn=_Collate(batch_size))
    it = ds.to_iter_dataset()
    if cfg.num_workers > 0:
        _ensure_absl_flags()
        it = it.mp_prefetch(grain.MultiprocessingOptions(num_workers=cfg.num_workers))
    return it


def epoch_batches(source: Sequence, epoch: int | None, cfg: PipelineConfig) -> Iterator[dict]:
    """Iterates the batches of one epoch (see `epoch_dataset`).

    With `num_workers > 0` the caller's script needs an `if __name__ == "__main__":` guard.
    """
    yield from epoch_dataset(source, epoch, cfg)


def prefetch(batches: Iterable[dict], depth: int = 3) -> Iterator[dict]:
    """Runs the host pipeline (JPEG decoding) in a thread, ``depth`` batches ahead of the
    jitted steps; an error in the thread is raised here."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()
    done = object()

    def put(item: Any) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        try:
            for b in batches:
                if not put(b):
                    return
        except BaseException as e:  # handed to the consumer
            put(e)
        put(done)

    threading.Thread(target=work, daemon=True).start()
    try:
        while True:
            item = q.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()  # a consumer that stops early (or fails) ends the worker too


def _ensure_absl_flags() -> None:
    # grain's worker processes read absl flags; unparsed flags raise in the workers.
    from absl import flags

    if not flags.FLAGS.is_parsed():
        flags.FLAGS.mark_as_parsed()


def batch_spec(cfg: PipelineConfig, num_objects: int, num_propositions: int, with_state: bool):
    """shape and dtype of every batch entry, e.g. to initialise a model before data arrives."""
    b, h, w = cfg.batch_size, cfg.height, cfg.width
    spec = {
        "images": ((b, 2, h, w, 3), np.uint8),
        "boxes": ((b, 2, num_objects, 4), np.float32),
        "present": ((b, 2, num_objects), np.bool_),
        "labels": ((b, 2, 2, num_propositions), np.bool_),
        "mask": ((b,), np.float32),
    }
    if with_state:
        spec["state"] = ((b, 2, num_propositions), np.bool_)
    return spec
