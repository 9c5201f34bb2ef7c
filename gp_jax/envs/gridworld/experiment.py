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
with `gp_jax.train.fit` (checkpoints, metrics.jsonl, TensorBoard, resume),
evaluates the full test split, and writes ``report.md`` and ``f1.png``.
"""

from __future__ import annotations

import functools
import json
import os
import queue
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import ml_collections
import numpy as np

from gp_jax import configs, train
from gp_jax import loss as loss_lib
from gp_jax import metrics as metrics_lib
from gp_jax import report as report_lib
from gp_jax.data import pipeline, records
from gp_jax.envs.gridworld import dataset, load_pddl
from gp_jax.pddl import Pddl
from gp_jax.pddl.combos import Combinations

MODELS = ("oracle", "dnf_ce", "half_dnf", "dnf_wce", "dnf_ce_unshared")
TITLES = {
    "oracle": "Oracle",
    "dnf_ce": "DNF CE",
    "half_dnf": "Half DNF",
    "dnf_wce": "DNF WCE",
    "dnf_ce_unshared": "DNF CE unshared",
}
SHARED = ("dnf_ce", "half_dnf", "dnf_wce")  # the models whose static literals are shared
# The paper's labels are never shared: its DNF CE figure applies to both of ours.
PAPER_TEST_F1 = {"oracle": 1.00, "dnf_ce": 0.96, "half_dnf": 0.94, "dnf_ce_unshared": 0.96}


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
    config.data = ml_collections.ConfigDict(
        {"dir": "", "train": 10000, "test": 10000, "image_size": 64, "seed": 0}
    )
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


def apply_overrides(config: ml_collections.ConfigDict, items: Sequence[str]) -> None:
    """``KEY=VALUE`` overrides, typed like the fields (`gp_jax.configs.apply_overrides`)."""
    configs.apply_overrides(config, items)


# ---------------------------------------------------------------------------------------
# Data


def layout_of(pddl: Pddl) -> train.Layout:
    """The domain layout with only the argument combinations some proposition uses.

    With the ternary ``connects`` the full table has 585 combinations of 9 objects, of which
    the 40 propositions use 33; the network computes only those.
    """
    cb = Combinations.from_pddl(pddl)
    used = np.unique(cb.prop_combination)
    remap = np.full(cb.num_combinations, -1, np.int64)
    remap[used] = np.arange(used.size)
    return train.Layout(
        propositions=pddl.propositions,
        predicates=pddl.predicates,
        objects=pddl.objects,
        table=cb.table[used],
        prop_predicate=cb.prop_predicate,
        prop_combination=remap[cb.prop_combination],
    )


def data_dir_for(config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> Path:
    d = config.data
    if d.dir:
        return Path(d.dir)
    return Path(workdir) / f"data-{d.train}-{d.test}-{d.image_size}px-seed{d.seed}"


def ensure_data(config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> dict[str, Any]:
    """Metadata of the experiment's data, generating the records first if they are missing."""
    d = config.data
    out = data_dir_for(config, workdir)
    want = {"train": d.train, "train_extra": d.train, "test": d.test}
    try:
        meta = records.read_metadata(out)
    except records.RecordError:
        meta = None
    if meta is not None:
        if meta.get("split_sizes") != want or meta.get("image_size") != d.image_size:
            raise ValueError(
                f"{out} holds other Gridworld data (splits {meta.get('split_sizes')}, "
                f"{meta.get('image_size')} px); expected {want}, {d.image_size} px. "
                "Remove it or set --config.data.dir elsewhere."
            )
        return meta
    t0 = time.perf_counter()
    meta = dataset.build(out, want, seed=d.seed, size=d.image_size, progress=bool(config.progress))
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


def _pipeline_config(
    config: ml_collections.ConfigDict, batch_size: int, seed: int, shuffle: bool
) -> pipeline.PipelineConfig:
    size = int(config.data.image_size)
    return pipeline.PipelineConfig(
        batch_size=batch_size,
        height=size,
        width=size,
        seed=seed,
        shuffle=shuffle,
        num_workers=0,
        with_state=True,
    )


def _prefetch(batches: Iterator[dict], depth: int = 3) -> Iterator[dict]:
    """Runs the host pipeline (JPEG decoding) in a thread, ahead of the jitted steps."""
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


def _source(config, examples: Sequence[dict], batch_size: int, shuffle: bool):
    """A `train.BatchSource`: seed -> the batches of one epoch."""

    def make(seed: int) -> Iterator[dict]:
        cfg = _pipeline_config(config, batch_size, seed, shuffle)
        return _prefetch(iter(pipeline.epoch_batches(examples, 0, cfg)))

    return make


# ---------------------------------------------------------------------------------------
# Training and evaluation


def _model_config(config: ml_collections.ConfigDict, mode: str) -> ml_collections.ConfigDict:
    c = ml_collections.ConfigDict(config.to_dict())
    c.loss_weighting = "class_balanced" if mode == "dnf_wce" else "none"
    return c


def _epoch_records(workdir: Path) -> list[dict[str, Any]]:
    path = workdir / "metrics.jsonl"
    if not path.is_file():
        return []
    with open(path, encoding="utf-8") as f:
        rows = [json.loads(line) for line in f if line.strip()]
    return [r for r in rows if r.get("kind") == "epoch"]


def _latest_epoch(workdir: Path) -> int:
    from gp_jax import checkpoint as ckpt_lib

    directory = workdir / "checkpoints"
    if not directory.is_dir():
        return 0
    manager = ckpt_lib.Checkpointer(directory)
    try:
        return int(manager.latest_step() or 0)
    finally:
        manager.close()


def train_model(
    config: ml_collections.ConfigDict,
    mode: str,
    workdir: Path,
    train_examples: Sequence[dict],
    extra_examples: Sequence[dict],
    test_examples: Sequence[dict],
    layout: train.Layout,
    changeable: np.ndarray,
    metadata: Mapping[str, Any],
) -> dict[str, Any]:
    """Trains one model epoch by epoch (resuming if interrupted), evaluating the first
    ``curve_examples`` test actions after each epoch and the whole test split at the end.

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
    curve_examples = test_examples[: int(c.curve_examples)]
    workdir.mkdir(parents=True, exist_ok=True)
    curve_path = workdir / "curve.json"
    curve: dict[str, dict] = {}
    if curve_path.is_file():
        with open(curve_path, encoding="utf-8") as f:
            curve = json.load(f)
    num_epochs = int(c.num_epochs)
    state = None
    start = _latest_epoch(workdir)
    for epoch in range(start + 1, num_epochs + 1):
        ce = ml_collections.ConfigDict(c.to_dict())
        ce.num_epochs = epoch  # fit resumes from epoch - 1 and trains one more
        t0 = time.perf_counter()
        state = train.fit(
            ce,
            workdir,
            _source(ce, view, ce.batch_size, shuffle=True),
            {},
            layout,
            steps_per_epoch=steps_per_epoch,
            label_counts=counts,
            metadata=dict(metadata),
        )
        conf = proposition_confusion(
            c, layout, state, _source(c, curve_examples, c.eval_batch_size, False)(c.seed)
        )
        curve[str(epoch)] = {
            "train_seconds": time.perf_counter() - t0,
            "f1": summarize_confusion(conf, layout)["overall_f1"],
            "f1_changeable": summarize_confusion(conf, layout, changeable)["overall_f1"],
        }
        with open(curve_path, "w", encoding="utf-8") as f:
            json.dump(curve, f, indent=1)
    if state is None:  # already trained: restore the last epoch
        state = train.fit(
            c, workdir, _source(c, view, c.batch_size, True), {}, layout,
            steps_per_epoch=steps_per_epoch, label_counts=counts, metadata=dict(metadata),
        )  # fmt: skip
    t0 = time.perf_counter()
    confusion = proposition_confusion(
        c, layout, state, _source(c, test_examples, c.eval_batch_size, shuffle=False)(c.seed)
    )
    eval_seconds = time.perf_counter() - t0
    train_records = [r for r in _epoch_records(workdir) if r["split"] == "train"]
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
        "train": train_records[-1] if train_records else None,
        "curve": [
            {"epoch": int(e), **v} for e, v in sorted(curve.items(), key=lambda x: int(x[0]))
        ],
        # Training (and per-epoch curve) time of every epoch, over all runs that trained it.
        "train_seconds": sum(v.get("train_seconds", 0.0) for v in curve.values()),
        "eval_seconds": eval_seconds,
        "train_actions": len(view) * (2 if mode == "half_dnf" else 1),
        "train_images": 2 * len(view),
        "labels_per_image": float(train_labels.any(axis=2).sum() / max(1, 2 * len(view))),
    }
    with open(workdir / "result.json", "w", encoding="utf-8") as f:
        json.dump(result, f, indent=1, sort_keys=True)
    return result


@functools.lru_cache(maxsize=8)
def _predict_fn(net, table: tuple, prop_combination: tuple, prop_predicate: tuple):
    """A jitted (variables, images [B, 2, H, W, 3], boxes, present) -> logits [B, 2, N]."""
    import jax
    import jax.numpy as jnp

    from gp_jax import model as model_lib

    pc = np.asarray(prop_combination, np.int32)
    pp = np.asarray(prop_predicate, np.int32)
    combos = np.asarray(table, np.int32)

    @jax.jit
    def predict(variables, images, boxes, present):
        b = images.shape[0]
        x = model_lib.normalize_images(images.reshape((2 * b, *images.shape[2:])))
        logits, _ = net.apply(
            variables,
            x,
            boxes.reshape((2 * b, *boxes.shape[2:])),
            present.reshape((2 * b, *present.shape[2:])),
            jnp.asarray(combos),
            train=False,
        )
        return logits.reshape((b, 2, *logits.shape[1:]))[:, :, pc, pp]

    return predict


def proposition_confusion(
    config: ml_collections.ConfigDict,
    layout: train.Layout,
    state: train.TrainState,
    batches: Iterator[dict],
) -> dict[str, np.ndarray]:
    """Confusion counts per proposition against the full states: ``{"tp", "fp", "fn", "tn"}``
    of int64 ``[N]``, pre and post images pooled; a proposition is predicted true when its
    logit is > 0 (as in `gp_jax.metrics`)."""
    net = train.build_net(config, layout)
    predict = _predict_fn(
        net,
        tuple(map(tuple, layout.table.tolist())),
        tuple(layout.prop_combination.tolist()),
        tuple(layout.prop_predicate.tolist()),
    )
    n = layout.num_propositions
    out = {k: np.zeros(n, np.int64) for k in ("tp", "fp", "fn", "tn")}
    for batch in batches:
        logits = np.asarray(
            predict(state.variables, batch["images"], batch["boxes"], batch["present"])
        )
        real = np.asarray(batch["mask"]) > 0
        pred = logits[real] > 0  # [b, 2, N]
        truth = np.asarray(batch["state"], bool)[real]
        out["tp"] += (pred & truth).sum(axis=(0, 1))
        out["fp"] += (pred & ~truth).sum(axis=(0, 1))
        out["fn"] += (~pred & truth).sum(axis=(0, 1))
        out["tn"] += (~pred & ~truth).sum(axis=(0, 1))
    return out


def summarize_confusion(
    confusion: Mapping[str, np.ndarray], layout: train.Layout, counted: np.ndarray | None = None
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
        "env": "gridworld",
        "image_size": int(config.data.image_size),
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
    report = format_report(summary)
    (workdir / "report.md").write_text(report, encoding="utf-8")
    return summary


def _generation_seconds(data_dir: Path) -> float | None:
    path = data_dir / "generation.json"
    if not path.is_file():
        return None
    with open(path, encoding="utf-8") as f:
        return float(json.load(f)["seconds"])


# ---------------------------------------------------------------------------------------
# Report


def plot_curves(results: Mapping[str, dict], path: Path) -> None:
    """Test F1 (curve subset) per epoch per model, like the paper's Fig. 5."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=120)
    for mode, r in results.items():
        xs = [p["epoch"] for p in r["curve"]]
        ys = [p["f1"] for p in r["curve"]]
        ax.plot(xs, ys, marker="o", label=TITLES[mode])
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("epoch")
    ax.set_ylabel("test F1 (full state, all propositions)")
    ax.set_title("Gridworld: full vs partial labels")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def format_report(summary: Mapping[str, Any]) -> str:
    """report.md: the headline table, per-predicate test F1, the data and the config."""
    results = summary["models"]
    data = summary["data"]
    cfg = summary["config"]
    lines = [
        "# Gridworld: full vs partial labels",
        "",
        f"Trained on {data['split_sizes']['train']} actions (Half DNF: "
        f"{2 * data['split_sizes']['train']} actions, one image each), tested on "
        f"{data['split_sizes']['test']} actions against the full ground-truth state "
        f"of both images. {cfg['num_epochs']} epochs, seed {cfg['seed']}, "
        f"{cfg['data']['image_size']} px frames. Wall time of this invocation "
        f"{summary['wall_seconds'] / 60:.1f} min (data generation included; a resumed run "
        "counts only what it redid: the *train min* columns add up every epoch's training).",
        "",
        *format_table(summary).splitlines(),
        "",
        f"*Test F1* counts all {data['num_propositions']} propositions (over distinct objects) "
        "of both images of "
        f"every test action; *changeable* counts only the {data['num_changeable']} that some "
        "action can change (where the agent, the things and the hand are, reachable, closed, "
        "locked), leaving out the static layout (`matches`, `connects`, where the door and "
        "the chest stand). DNF CE, Half DNF and DNF WCE share static literals across their "
        "training examples (all scenes show one problem, whose layout no action changes); "
        "DNF CE unshared labels each example by its own action alone, as the paper does, "
        "and so sees a key's match only where the key is tried at a lock. *Train F1* is "
        "measured during the last epoch against the labels each model trains on (full "
        "states for Oracle, partial labels for the others); *labels / image* is how many "
        "propositions those labels decide per training image.",
        "",
        "## Test F1 per predicate (all propositions)",
        "",
        "| predicate | " + " | ".join(TITLES[m] for m in results) + " |",
        "| --- |" + " ---: |" * len(results),
    ]
    first = next(iter(results.values()))["test"]["metrics"]
    for name in first:
        cells = [f"{r['test']['metrics'][name]['f1']:.4f}" for r in results.values()]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"## Test F1 per epoch (first {cfg['curve_examples']} test actions; see f1.png)",
        "",
        "| epoch | " + " | ".join(TITLES[m] for m in results) + " |",
        "| ---: |" + " ---: |" * len(results),
    ]
    epochs = sorted({p["epoch"] for r in results.values() for p in r["curve"]})
    for e in epochs:
        cells = []
        for r in results.values():
            point = [p for p in r["curve"] if p["epoch"] == e]
            cells.append(f"{point[0]['f1']:.4f}" if point else "-")
        lines.append(f"| {e} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Test errors per proposition (false positives / false negatives, images)",
        "",
        "| proposition | " + " | ".join(TITLES[m] for m in results) + " |",
        "| --- |" + " ---: |" * len(results),
    ]
    names = sorted(
        {n for r in results.values() for n in r["test_errors"]},
        key=lambda n: (
            -max(
                r["test_errors"].get(n, {"fp": 0, "fn": 0})["fp"]
                + r["test_errors"].get(n, {"fp": 0, "fn": 0})["fn"]
                for r in results.values()
            )
        ),
    )
    for name in names[:15]:
        cells = []
        for r in results.values():
            e = r["test_errors"].get(name, {"fp": 0, "fn": 0})
            cells.append(f"{e['fp']} / {e['fn']}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    gen = data.get("generation_seconds")
    lines += [
        "",
        "## Data",
        "",
        f"- records: `{data['dir']}`, splits {json.dumps(data['split_sizes'])}"
        + ("" if gen is None else f", generated in {gen:.0f} s"),
        f"- sampler: {json.dumps(data['sampler'])}",
        f"- network: {data['num_combinations']} argument combinations per image",
        "",
        *report_lib.config_section(cfg),
    ]
    return "\n".join(lines)


def format_table(summary: Mapping[str, Any]) -> str:
    """The headline table: test and train F1 per model (printed by the command line)."""
    lines = [
        "| model | test F1 | test avg F1 | test accuracy | test F1 changeable | train F1 "
        "| labels / image | paper test F1 | train min | eval min |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for mode, r in summary["models"].items():
        t = r["test"]
        paper = PAPER_TEST_F1.get(mode)
        train_f1 = "-" if r["train"] is None else f"{r['train']['overall_f1']:.4f}"
        paper_f1 = "-" if paper is None else f"{paper:.2f}"
        lines.append(
            f"| {TITLES[mode]} | {t['overall_f1']:.4f} | {t['average_f1']:.4f} | "
            f"{t['overall_accuracy']:.4f} | {r['test_changeable']['overall_f1']:.4f} | "
            f"{train_f1} | {r['labels_per_image']:.1f} | {paper_f1} | "
            f"{r['train_seconds'] / 60:.1f} | {r['eval_seconds'] / 60:.1f} |"
        )
    return "\n".join(lines)
