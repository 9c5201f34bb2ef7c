"""The Gridworld experiment (paper Sec. V-A, Fig. 5): full vs partial labels.

Four models are trained on the same sampled actions and tested on the same
test actions against the full ground-truth state (every proposition counts):

* ``oracle``: labels from the full pre and post states;
* ``dnf_ce``: the actions' partial (DNF) labels, cross entropy;
* ``half_dnf``: partial labels, but each action keeps only its pre image
  (``train`` split) or only its post image (``train_extra`` split): twice the
  actions for the same number of images. A batch row pairs the pre image of
  ``train[i]`` with the post image of ``train_extra[i]``, so the cost per
  epoch equals DNF CE's;
* ``dnf_wce``: partial labels, class-balanced cross entropy (Cui et al.);
* ``dnf_ce_unshared``: DNF CE with each example labelled by its own action alone,
  as in the paper.

The three DNF models share static literals across their training examples
(`Pddl.share_static`): every scene shows the same problem, whose layout
(which key matches which lock, what the door connects) no action changes, so
``matches(door_key, door)``, labelled where the key unlocks the door, is known in
every scene. This uses the action labels only, never the full states or the
problem's ``:init``; ``dnf_ce_unshared`` measures what it buys.

`run(config, workdir)` generates the data when it is missing, trains each model
with one `gp_jax.train.fit` call (checkpoints, metrics.jsonl, TensorBoard, resume; the
F1 curve on the first test actions is its per-epoch evaluator), evaluates the full
test split, and writes ``report.md`` and ``f1.png`` (`gp_jax.envs.gridworld.report`).
The config is ``configs/gridworld.py``.
"""

from __future__ import annotations

import functools
import json
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import ml_collections
import numpy as np

from gp_jax import configs, train
from gp_jax import loss as loss_lib
from gp_jax import metrics as metrics_lib
from gp_jax import model as model_lib
from gp_jax.data import pipeline, records
from gp_jax.envs.gridworld import BOX_EVIDENCE, dataset, load_pddl
from gp_jax.envs.gridworld import decoded as decoded_lib
from gp_jax.envs.gridworld.report import TITLES, format_report, plot_curves
from gp_jax.pddl import Pddl
from gp_jax.pddl import stored as stored_pddl
from gp_jax.pddl.combos import Layout

MODELS = ("oracle", "dnf_ce", "half_dnf", "dnf_wce", "dnf_ce_unshared")
SHARED = ("dnf_ce", "half_dnf", "dnf_wce")  # the models whose static literals are shared


def get_config() -> ml_collections.ConfigDict:
    """The default (full) experiment: 10,000 training and 10,000 test actions, seed 0.

    The model is the ``cpu`` preset of `gp_jax.model`, cut down further so that the five
    models train in well under an hour on two CPU cores: a 16-wide ResNet-18 to layer 2
    (stride 8, one block per stage) on 64 x 64 frames, trained from scratch, RoIAlign 4 x 4,
    one 32-wide bottleneck block in the head.
    """
    config = configs.get_config("cpu")
    config.expect_pretrained = False  # by design: the renderings are not natural images
    m = config.model
    m.backbone.width = 16
    m.backbone.blocks = (1, 1)
    m.backbone.num_stages = 2
    m.roi_size = 4
    m.box_channels = 8
    m.head_width = 32
    m.head_blocks = 1
    config.num_epochs = 5  # test F1 levels off after 2-3 epochs (measured at 10,000 actions)
    config.batch_size = 32
    config.learning_rate = 1e-3  # from scratch (the paper's 1e-4 fine-tunes ImageNet weights)
    config.lr_decay_epochs = 2
    config.eval_target = "state"
    config.log_every_steps = 50
    config.checkpoint_max_to_keep = 2
    config.models = ",".join(MODELS)
    config.input = configs.input_config(64, 64)  # square renderings of this side
    config.data = ml_collections.ConfigDict({"dir": "", "train": 10000, "test": 10000, "seed": 0})
    config.curve_examples = 2000  # test examples evaluated after every epoch (the F1 curve)
    config.eval_batch_size = 64
    return config


def quick(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """The ``--quick`` smoke-test version: 1,000 actions, 3 epochs (1.8 min on two idle cores)."""
    config = ml_collections.ConfigDict(config.to_dict())
    config.data.train = 1000
    config.data.test = 256
    config.num_epochs = 3
    config.curve_examples = 256
    config.log_every_steps = 8
    return config


# ---------------------------------------------------------------------------------------
# Data


def layout_of(pddl: Pddl) -> Layout:
    """The domain layout with only the argument combinations some proposition uses.

    With the ternary ``connects`` the full table has 585 combinations of 9 objects, of which
    the 40 propositions use 33; the network computes only those.
    """
    return Layout.from_pddl(pddl).select()


def image_size(config: ml_collections.ConfigDict) -> int:
    """The side of the square renderings, ``config.input.height`` (= ``input.width``)."""
    size = config.input
    if int(size.height) != int(size.width) or int(size.target_height) not in (0, int(size.height)):
        raise ValueError(
            f"config.input: Gridworld frames are square renderings; got height {size.height}, "
            f"width {size.width}, target_height {size.target_height} (set height = width)"
        )
    return int(size.height)


def data_dir_for(config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> Path:
    d = config.data
    if d.dir:
        return Path(d.dir)
    return Path(workdir) / f"data-{d.train}-{d.test}-{image_size(config)}px-seed{d.seed}"


def ensure_data(config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> dict[str, Any]:
    """Metadata of the experiment's data, generating the records first if they are missing."""
    d = config.data
    size = image_size(config)
    out = data_dir_for(config, workdir)
    want = {"train": d.train, "train_extra": d.train, "test": d.test}
    try:
        meta = records.read_metadata(out)
    except records.RecordError:
        meta = None
    if meta is not None:
        if meta.get("split_sizes") != want or meta.get("image_size") != size:
            raise ValueError(
                f"{out} holds other Gridworld data (splits {meta.get('split_sizes')}, "
                f"{meta.get('image_size')} px); expected {want}, {size} px. "
                "Remove it or set --config.data.dir elsewhere."
            )
        return meta
    t0 = time.perf_counter()
    meta = dataset.build(out, want, seed=d.seed, size=size, progress=bool(config.progress))
    meta["generation_seconds"] = time.perf_counter() - t0
    with open(out / "generation.json", "w", encoding="utf-8") as f:
        json.dump({"seconds": meta["generation_seconds"]}, f)
    return meta


def load_split(data_dir: str | os.PathLike, split: str) -> list[dict[str, Any]]:
    """Every example of a split, in memory (frames stay JPEG bytes)."""
    return list(records.open_split(data_dir, split))


class LabelledView(Sequence):
    """The training examples of one model: labels (and pairing) per its mode.

    Args:
      examples: the ``train`` split's examples.
      mode: one of MODELS.
      extra: the ``train_extra`` split's examples (``half_dnf`` only).
      pddl: the domain whose static propositions the SHARED modes share (default: the
        Gridworld's).
    """

    def __init__(
        self,
        examples: Sequence[dict],
        mode: str,
        extra: Sequence[dict] | None = None,
        pddl: Pddl | None = None,
    ) -> None:
        if mode not in MODELS:
            raise ValueError(f"unknown model {mode!r}; expected one of {MODELS}")
        if mode == "half_dnf" and (extra is None or len(extra) < len(examples)):
            raise ValueError("half_dnf needs a train_extra split as long as train")
        self.examples, self.mode, self.extra = examples, mode, extra
        self._shared = None  # bool [E, 2, 2, N]
        if mode in SHARED and len(examples):
            own = np.stack([self._pair(i)["labels"] for i in range(len(self))])
            ids = [str(ex["id"]) for ex in self.examples]
            if mode == "half_dnf":
                ids = [f"{a} (pre) / {b['id']} (post)" for a, b in zip(ids, extra, strict=False)]
            self._shared = (pddl or load_pddl()).share_static(own, example_ids=ids)

    def __len__(self) -> int:
        return len(self.examples)

    def _pair(self, i: int) -> dict:
        ex = dict(self.examples[i])
        if self.mode == "oracle":
            state = np.asarray(ex["state"], bool)
            ex["labels"] = np.stack([state, ~state], axis=1)  # [2 (pre|post), 2 (pos|neg), N]
        elif self.mode == "half_dnf":
            post = self.extra[i]
            for k in ("frames", "boxes", "present"):
                ex[f"post_{k}"] = post[f"post_{k}"]
            ex["labels"] = np.stack([ex["labels"][0], post["labels"][1]])
            ex["state"] = np.stack([ex["state"][0], post["state"][1]])
        return ex

    def __getitem__(self, i):  # type: ignore[override]
        ex = self._pair(i)
        if self._shared is not None:
            ex["labels"] = self._shared[i]
        return ex

    def labels(self) -> np.ndarray:
        """All training labels: bool [E, 2, 2, N]."""
        if self._shared is not None:
            return self._shared
        return np.stack([self[i]["labels"] for i in range(len(self))])


def _source(
    config: ml_collections.ConfigDict, examples: Sequence[dict], batch_size: int, shuffle: bool
) -> train.BatchSource:
    """A `train.BatchSource`: epoch -> its batches, decoded in a thread ahead of the steps."""
    cfg = pipeline.from_config(config, batch_size, shuffle=shuffle, with_state=True)
    return lambda epoch: pipeline.prefetch(pipeline.epoch_batches(examples, epoch, cfg))


# ---------------------------------------------------------------------------------------
# Training and evaluation


def _model_config(config: ml_collections.ConfigDict, mode: str) -> ml_collections.ConfigDict:
    c = ml_collections.ConfigDict(config.to_dict())
    c.loss_weighting = "class_balanced" if mode == "dnf_wce" else "none"
    return c


def train_model(
    config: ml_collections.ConfigDict,
    mode: str,
    workdir: Path,
    train_examples: Sequence[dict],
    extra_examples: Sequence[dict],
    test_examples: Sequence[dict],
    layout: Layout,
    changeable: np.ndarray,
    metadata: Mapping[str, Any],
) -> dict[str, Any]:
    """Trains one model (resuming if interrupted), evaluating the first ``curve_examples``
    test actions after each epoch and the whole test split at the end.

    Scores are against the full states, over all N propositions and over the ``changeable``
    ones (bool [N]).
    """
    c = _model_config(config, mode)
    view = LabelledView(train_examples, mode, extra_examples)
    steps_per_epoch = pipeline.num_batches(len(view), c.batch_size)
    train_labels = view.labels()  # [E, 2, 2, N]
    counts = None
    if c.loss_weighting == "class_balanced":
        counts = loss_lib.label_counts(train_labels, layout.prop_predicate, layout.num_predicates)
    curve_source = _source(c, test_examples[: int(c.curve_examples)], c.eval_batch_size, False)

    def curve(state: train.TrainState) -> dict[str, float]:
        conf = proposition_confusion(c, layout, state, curve_source(None))
        return {
            "f1": summarize_confusion(conf, layout)["overall_f1"],
            "f1_changeable": summarize_confusion(conf, layout, changeable)["overall_f1"],
        }

    state = train.fit(
        c,
        workdir,
        _source(c, view, c.batch_size, shuffle=True),
        {},
        layout,
        steps_per_epoch=steps_per_epoch,
        label_counts=counts,
        metadata=dict(metadata),
        evaluators={"curve": curve},
    )
    t0 = time.perf_counter()
    confusion = proposition_confusion(
        c, layout, state, _source(c, test_examples, c.eval_batch_size, shuffle=False)(None)
    )
    eval_seconds = time.perf_counter() - t0
    # thresholded, enumerated and decoded states (issue 22)
    t0 = time.perf_counter()
    decoded = decoded_lib.evaluate(
        load_pddl(), layout, train.build_net(c, layout), state.variables,
        _source(c, test_examples, c.eval_batch_size, shuffle=False)(None), changeable,
    )  # fmt: skip
    decode_seconds = time.perf_counter() - t0
    epochs = train.read_metrics(workdir, "epoch")
    train_records = {r["epoch"]: r for r in epochs if r["split"] == "train"}
    errors = {
        name: {"fp": int(confusion["fp"][n]), "fn": int(confusion["fn"][n])}
        for n, name in enumerate(layout.propositions)
        if confusion["fp"][n] or confusion["fn"][n]
    }
    result = {
        "model": mode,
        "test": summarize_confusion(confusion, layout),
        "test_changeable": summarize_confusion(confusion, layout, changeable),
        "test_errors": errors,
        "train": train_records[max(train_records)] if train_records else None,
        "curve": [
            {
                "epoch": r["epoch"],
                "f1": r["f1"],
                "f1_changeable": r["f1_changeable"],
                "train_seconds": train_records[r["epoch"]]["seconds"],
            }
            for r in epochs
            if r["split"] == "curve"
        ],
        # Training time of every epoch, over all runs that trained it.
        "train_seconds": sum(r["seconds"] for r in train_records.values()),
        "eval_seconds": eval_seconds,
        "decoded": decoded,
        "decode_seconds": decode_seconds,
        "train_actions": len(view) * (2 if mode == "half_dnf" else 1),
        "train_images": 2 * len(view),
        "labels_per_image": float(train_labels.any(axis=2).sum() / max(1, 2 * len(view))),
    }
    with open(workdir / "result.json", "w", encoding="utf-8") as f:
        json.dump(result, f, indent=1, sort_keys=True)
    return result


@functools.partial(jax.jit, static_argnames=("net", "layout"))
def _pair_logits(variables, images, boxes, present, *, net, layout):
    """images [B, 2, H, W, 3], boxes [B, 2, O, 4], present [B, 2, O] -> logits [B, 2, N]."""
    b = images.shape[0]
    logits, _, _ = model_lib.proposition_logits(
        net,
        variables,
        images.reshape((2 * b, *images.shape[2:])),
        boxes.reshape((2 * b, *boxes.shape[2:])),
        present.reshape((2 * b, *present.shape[2:])),
        layout,
    )
    return logits.reshape((b, 2, logits.shape[-1]))


def proposition_confusion(
    config: ml_collections.ConfigDict,
    layout: Layout,
    state: train.TrainState,
    batches: Iterable[dict],
) -> dict[str, np.ndarray]:
    """Confusion counts per proposition against the full states: ``{"tp", "fp", "fn", "tn"}``
    of int64 ``[N]``, pre and post images pooled; a proposition is predicted true when its
    logit is > 0 (as in `gp_jax.metrics`)."""
    net = train.build_net(config, layout)
    n = layout.num_propositions
    out = {k: np.zeros(n, np.int64) for k in ("tp", "fp", "fn", "tn")}
    for batch in batches:
        logits = np.asarray(
            _pair_logits(
                state.variables, batch["images"], batch["boxes"], batch["present"],
                net=net, layout=layout,
            )
        )  # fmt: skip
        real = np.asarray(batch["mask"]) > 0
        pred = logits[real] > 0  # [b, 2, N]
        truth = np.asarray(batch["state"], bool)[real]
        out["tp"] += (pred & truth).sum(axis=(0, 1))
        out["fp"] += (pred & ~truth).sum(axis=(0, 1))
        out["fn"] += (~pred & truth).sum(axis=(0, 1))
        out["tn"] += (~pred & ~truth).sum(axis=(0, 1))
    return out


def summarize_confusion(
    confusion: Mapping[str, np.ndarray], layout: Layout, counted: np.ndarray | None = None
) -> dict[str, Any]:
    """Per-proposition counts -> scores per predicate, Overall and Average, as
    `gp_jax.train.evaluate` reports them; only the ``counted`` propositions (bool [N],
    default all) count, and predicates with none of them are left out."""
    counted = np.ones(layout.num_propositions, bool) if counted is None else np.asarray(counted)
    keep = sorted({int(layout.prop_predicate[n]) for n in np.flatnonzero(counted)})
    index = {p: i for i, p in enumerate(keep)}
    counts = {}
    for k, v in confusion.items():
        per = np.zeros(len(keep), np.int64)
        for n in np.flatnonzero(counted):
            per[index[int(layout.prop_predicate[n])]] += v[n]
        counts[k] = per
    table = metrics_lib.summarize(counts, [layout.predicates[p] for p in keep])
    return {
        "num_propositions": int(counted.sum()),
        "overall_f1": table["Overall"]["f1"],
        "overall_accuracy": table["Overall"]["accuracy"],
        "average_f1": table["Average"]["f1"],
        "metrics": table,
    }


def run(config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> dict[str, Any]:
    """The whole experiment: data (generated if missing), every model, report.md, f1.png."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    models = [m.strip() for m in str(config.models).split(",") if m.strip()]
    for m in models:
        if m not in MODELS:
            raise ValueError(f"config.models: unknown model {m!r}; expected some of {MODELS}")
    meta = ensure_data(config, workdir)
    data_dir = data_dir_for(config, workdir)
    pddl = load_pddl()
    if meta["propositions"] != list(pddl.propositions):
        raise ValueError(f"{data_dir}: made with another Gridworld domain; remove it")
    layout = layout_of(pddl)
    changeable = np.asarray(meta["changeable"], bool)  # what actions can change: perceived
    train_examples = load_split(data_dir, "train")
    extra_examples = load_split(data_dir, "train_extra")
    test_examples = load_split(data_dir, "test")
    ckpt_meta = {
        "domain_hash": meta["domain_hash"],
        "label_rule": meta.get("label_rule", pddl.label_rule),
        "env": "gridworld",
        # the domain text and box evidence: a checkpoint alone decodes states (issue 22)
        **stored_pddl.pddl_metadata(pddl),
        "box_evidence": BOX_EVIDENCE.to_dict(),
    }
    results = {}
    for mode in models:
        results[mode] = train_model(
            config,
            mode,
            workdir / "models" / mode,
            train_examples,
            extra_examples,
            test_examples,
            layout,
            changeable,
            ckpt_meta,
        )
    summary = {
        "models": results,
        "data": {
            "dir": str(data_dir),
            "split_sizes": meta["split_sizes"],
            "sampler": meta.get("sampler"),
            "generation_seconds": _generation_seconds(data_dir),
            "num_propositions": pddl.num_propositions,
            "num_changeable": int(changeable.sum()),
            "num_combinations": layout.num_combinations,
        },
        "config": json.loads(config.to_json()),
        "wall_seconds": time.perf_counter() - t_start,
    }
    with open(workdir / "results.json", "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=1, sort_keys=True)
    plot_curves(results, workdir / "f1.png")
    report = format_report(summary) + decoded_lib.report_section(results, TITLES)
    (workdir / "report.md").write_text(report, encoding="utf-8")
    return summary


def _generation_seconds(data_dir: Path) -> float | None:
    path = data_dir / "generation.json"
    if not path.is_file():
        return None
    with open(path, encoding="utf-8") as f:
        return float(json.load(f)["seconds"])
