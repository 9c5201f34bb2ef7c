"""The 20BN experiments (paper Sec. V-B, Table I): DNF CE and DNF WCE on Something-Something v2.

The library behind ``python -m experiments.20bn_wce`` and ``python -m experiments.20bn_ce``
(configs ``configs/20bn_wce.py``, ``configs/20bn_ce.py``)::

    python -m experiments.20bn_wce --data-dir DATA --workdir runs/20bn_wce \\
        --config.backbone_weights=resnet50.safetensors [--config.KEY=VALUE ...]
    python -m experiments.20bn_wce --data-dir DATA --workdir runs/20bn_wce --mode=predict

``--mode=train`` (default) trains with :func:`gp_jax.train.fit` (resuming from the latest
checkpoint in ``WORKDIR/checkpoints``, evaluating on val after every epoch), then evaluates
the test split and writes ``report.md`` (Table I), ``per_predicate_f1.png``, ``curves.png``
and ``results.json`` into the workdir. ``--mode=report`` only redoes the test evaluation and
the report from the latest checkpoint; ``--mode=predict`` writes Fig. 1-style PNGs of chosen
test videos under ``WORKDIR/predict/``.

Data: the records of ``python -m data_prep.build_shards`` (splits train, val, test). Without
them the command stops and says how to build them (:class:`MissingRecordsError`).

Several devices: when more than one device is visible (and ``config.sharding`` is "auto"),
each batch is split over a 1-D ``jax.sharding.Mesh`` (axis "batch"), parameters and optimizer
state replicated (``gp_jax.train.fit(..., mesh=...)``).

Several processes (hosts): ``config.distributed`` (:mod:`gp_jax.train.distributed`) or the
cluster's environment names the process group; ``--mode=train`` then joins it, the mesh spans
every process's devices, each process decodes its own rows of every batch, all processes save
the checkpoints, and process 0 alone writes ``metrics.jsonl``, TensorBoard and the report.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import ml_collections
import numpy as np

from gp_jax import checkpoint as ckpt_lib
from gp_jax import configs, train
from gp_jax import loss as loss_lib
from gp_jax import report as report_lib
from gp_jax.data import pipeline, records
from gp_jax.envs.twentybn.report import RESULTS_FILE, TITLES, format_report, literals_of
from gp_jax.pddl.combos import Layout
from gp_jax.train import distributed

LOSSES = ("ce", "wce")
MODES = ("train", "report", "predict")
SPLITS = ("train", "val", "test")
REPORT_FILE = "report.md"
COUNTS_FILE = "label_counts.json"


class MissingRecordsError(FileNotFoundError):
    """No usable records at ``--data-dir``; the message says how to build them."""


# ---------------------------------------------------------------------------------------
# Config


def get_config(loss: str = "wce") -> ml_collections.ConfigDict:
    """The paper's 20BN configuration for ``loss`` ("ce" = DNF CE, "wce" = DNF WCE).

    Model ``paper``: ResNet-50 conv1..layer3 (stride 16), frozen, ImageNet weights from
    ``backbone_weights`` (a local torchvision export, see ``gp_jax.model.weights``), 2048-wide
    head. AdamW 1e-4 (weight decay 0.01), step decay x0.5 every 4 epochs, clip norm 1, 20
    epochs; batch 32 (WCE) or 16 (CE). WCE: class-balanced weights with beta from the
    geometric mean of the training label counts (``cb_beta = -1``).

    Fields beyond :func:`gp_jax.configs.get_config`:
      loss: "ce" or "wce" (sets ``loss_weighting``).
      input.height, input.width: padded frame size (SSv2: 240 high, <= 494 wide);
        input.target_height: resize frames to this height first (0: keep);
      data.num_workers: grain decoding processes; data.eval_batch_size (0: batch_size);
        data.eval_frames: the keyframes val and test see (``gp_jax.data.pipeline.EVAL_FRAMES``):
        "first" (default, the original's protocol: the first pre keyframe and the earliest
        stored post keyframe), "all" (every (pre k, post k) pair) or "random" (seeded draw).
      sharding: "auto" (split batches over all devices when there are several) or "none".
      distributed: the process group of a multi-host run (``coordinator_address``,
        ``num_processes``, ``process_id``; empty / 0 / -1 read the cluster's environment, see
        :mod:`gp_jax.train.distributed`); one process by default.
      predict.videos: comma-separated test video ids for ``--mode=predict`` ("" = spread
        ``predict.count`` over the test split); predict.split; predict.step (-1: latest).
    """
    if loss not in LOSSES:
        raise ValueError(f"loss: expected one of {LOSSES}, got {loss!r}")
    config = configs.get_config("paper")
    config.loss = loss
    config.loss_weighting = "class_balanced" if loss == "wce" else "none"
    config.batch_size = 32 if loss == "wce" else 16
    config.num_epochs = 20
    config.log_every_steps = 50
    config.input = configs.input_config(240, 496)
    config.data = ml_collections.ConfigDict(
        {"num_workers": 0, "eval_batch_size": 0, "eval_frames": "first"}
    )
    config.sharding = "auto"
    config.distributed = distributed.config()
    config.predict = ml_collections.ConfigDict(
        {"videos": "", "count": 4, "split": "test", "step": -1}
    )
    return config


def quick(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """The ``--quick`` smoke-run version: the ``tiny`` model on 64 x 128 frames, 2 epochs.

    The tiny backbone is random (no weights file) and frozen, so only the head learns; the
    numbers of such a run say that the pipeline works, not how well the method does.
    """
    from gp_jax import model as model_lib

    config = ml_collections.ConfigDict(config.to_dict())
    config.model_name = "tiny"
    config.model = model_lib.model_config("tiny")
    config.input = configs.input_config(64, 128, target_height=64)
    config.num_epochs = 2
    config.batch_size = 8
    config.learning_rate = 1e-3  # the head learns from scratch
    config.lr_decay_epochs = 1
    config.log_every_steps = 2
    config.checkpoint_max_to_keep = 2
    return config


# ---------------------------------------------------------------------------------------
# Data


def missing_records_message(data_dir: str | os.PathLike, why: str) -> str:
    """What to do when ``data_dir`` has no records: build them, or try the sample."""
    d = os.fspath(data_dir)
    return (
        f"no 20BN records at {d}: {why}.\n"
        "Build them from Something-Something v2 and the Something-Else boxes:\n"
        f"    python -m data_prep.build_shards --ssv2 SSV2_DIR --boxes BOXES_DIR --out {d}\n"
        "or try the pipeline on a small generated sample first:\n"
        "    python -m data_prep.make_sample --out runs/sample\n"
        "    python -m data_prep.build_shards --ssv2 runs/sample --boxes runs/sample/boxes "
        f"--out {d}\n"
        "then pass that folder as --data-dir (see BUILD.md)."
    )


def check_records(data_dir: str | os.PathLike, pddl: Any) -> dict[str, Any]:
    """The metadata of ``data_dir`` after checking it holds usable 20BN records.

    Raises:
      MissingRecordsError: no finalized records, or an empty train or test split.
      ValueError: records of another domain.
    """
    path = Path(data_dir)
    if not path.is_dir():
        raise MissingRecordsError(missing_records_message(path, "the folder does not exist"))
    try:
        meta = records.read_metadata(path)
    except records.RecordError:
        what = "no metadata.json (not a finalized build_shards output)"
        if (path / "build_report.json").is_file():
            what = "build_shards wrote no examples (see build_report.json there)"
        raise MissingRecordsError(missing_records_message(path, what)) from None
    sizes = meta.get("split_sizes", {})
    for split in ("train", "test"):
        if not sizes.get(split):
            raise MissingRecordsError(
                missing_records_message(path, f"its {split!r} split is empty (splits: {sizes})")
            )
    if list(meta.get("propositions", [])) != list(pddl.propositions):
        raise ValueError(
            f"{path / records.METADATA_FILE}: the records were built with another 20BN domain "
            f"(domain_hash {meta.get('domain_hash')}, {len(meta.get('propositions', []))} "
            f"propositions; this code has {len(pddl.propositions)}). Rebuild them with "
            "python -m data_prep.build_shards."
        )
    return meta


def layout_of(pddl: Any) -> Layout:
    """The 20BN layout: every argument combination (16 for hand, a, b, c)."""
    return Layout.from_pddl(pddl)


def batch_source(
    config: ml_collections.ConfigDict, source: Sequence, batch_size: int, shuffle: bool
) -> train.BatchSource:
    """A :data:`gp_jax.train.BatchSource`: ``epoch -> its batches`` (None: a fixed view);
    with several processes, this process's rows of each batch of ``batch_size``."""
    cfg = pipeline.from_config(config, batch_size, shuffle=shuffle, with_state=False)
    cfg = distributed.process_shard(cfg)
    return lambda epoch: pipeline.epoch_batches(source, epoch, cfg)


def eval_batch_size(config: ml_collections.ConfigDict) -> int:
    return int(config.data.eval_batch_size) or int(config.batch_size)


def train_label_counts(
    source: Sequence, layout: Layout, cache: Path | None, domain_hash: str | None
) -> np.ndarray:
    """``[2, P]`` label counts of the training split (cached in ``cache`` for resumed runs)."""
    if cache is not None and cache.is_file():
        saved = json.loads(cache.read_text())
        if saved.get("domain_hash") == domain_hash and saved.get("num_examples") == len(source):
            return np.asarray(saved["counts"], np.int64)
    counts = np.zeros((2, layout.num_predicates), np.int64)
    for ex in source:
        counts += loss_lib.label_counts(ex["labels"], layout.prop_predicate, layout.num_predicates)
    if cache is not None:
        # write-then-rename: the processes of a multi-process run may read it meanwhile
        tmp = cache.with_name(f"{cache.name}.{jax.process_index()}-{os.getpid()}.tmp")
        tmp.write_text(
            json.dumps(
                {"domain_hash": domain_hash, "num_examples": len(source), "counts": counts.tolist()}
            )
        )
        os.replace(tmp, cache)
    return counts


# ---------------------------------------------------------------------------------------
# Several devices


def make_mesh(config: ml_collections.ConfigDict) -> jax.sharding.Mesh | None:
    """A 1-D mesh ("batch") over every device (of every process), or None for one device /
    sharding off."""
    if config.sharding not in ("auto", "none"):
        raise ValueError(f"config.sharding: expected 'auto' or 'none', got {config.sharding!r}")
    devices = jax.devices()
    if config.sharding == "none" and jax.process_count() > 1:
        raise ValueError(
            f"config.sharding='none' with {jax.process_count()} processes: a multi-process "
            "run splits every batch over all processes' devices; use 'auto'"
        )
    if config.sharding == "none" or len(devices) < 2:
        return None
    for name, size in (("batch_size", config.batch_size), ("eval", eval_batch_size(config))):
        if int(size) % len(devices):
            raise ValueError(
                f"config.{'data.eval_batch_size' if name == 'eval' else name}={size} does not "
                f"split over {len(devices)} devices; use a multiple of {len(devices)} or "
                "--config.sharding=none"
            )
    return distributed.global_mesh()


# ---------------------------------------------------------------------------------------
# Training, evaluation, report


class Experiment:
    """The data, domain and config of one 20BN run (shared by the three modes)."""

    def __init__(
        self, config: ml_collections.ConfigDict, data_dir: str | os.PathLike, workdir: str
    ) -> None:
        from gp_jax.envs import twentybn

        self.config = config
        self.data_dir = Path(data_dir)
        self.workdir = Path(workdir)
        self.pddl = twentybn.load_pddl()
        self.meta = check_records(self.data_dir, self.pddl)
        self.layout = layout_of(self.pddl)
        self.sizes = dict(self.meta["split_sizes"])

    def split(self, name: str) -> Sequence:
        return records.open_split(self.data_dir, name)

    @property
    def steps_per_epoch(self) -> int:
        return pipeline.num_batches(self.sizes["train"], int(self.config.batch_size))

    def ckpt_metadata(self) -> dict[str, Any]:
        return {
            "domain_hash": self.meta.get("domain_hash"),
            "label_rule": self.meta.get("label_rule"),
            "env": "twentybn",
            "loss": str(self.config.loss),
        }


def check_weights(config: ml_collections.ConfigDict) -> None:
    path = str(config.get("backbone_weights", "") or "")
    if path and not os.path.isfile(path):
        raise FileNotFoundError(
            f"--config.backbone_weights={path}: file not found. Export torchvision's ImageNet "
            "weights once on a machine with torch: python -m gp_jax.model.weights export "
            "--arch resnet50 --out resnet50.safetensors"
        )


def train_and_evaluate(
    config: ml_collections.ConfigDict, data_dir: str | os.PathLike, workdir: str | os.PathLike
) -> dict[str, Any]:
    """Trains (resuming), evaluates on val every epoch, then test; writes the report (joins
    the process group of ``config.distributed`` first, when it names several processes)."""
    distributed.initialize(config.get("distributed"))
    check_weights(config)
    exp = Experiment(config, data_dir, os.fspath(workdir))
    exp.workdir.mkdir(parents=True, exist_ok=True)
    train_src = exp.split("train")
    counts = None
    if config.loss_weighting == "class_balanced":
        counts = train_label_counts(
            train_src, exp.layout, exp.workdir / COUNTS_FILE, exp.meta.get("domain_hash")
        )
    evals = {}
    if exp.sizes.get("val"):
        evals["val"] = batch_source(config, exp.split("val"), eval_batch_size(config), False)
    else:
        print(f"note: {exp.data_dir} has no val examples; no per-epoch validation", file=sys.stderr)
    mesh = make_mesh(config)
    source = batch_source(config, train_src, int(config.batch_size), True)
    kwargs = dict(
        steps_per_epoch=exp.steps_per_epoch, label_counts=counts, metadata=exp.ckpt_metadata()
    )
    t0 = time.perf_counter()
    start_step = ckpt_lib.latest_step(exp.workdir / "checkpoints") * exp.steps_per_epoch
    state = train.fit(config, exp.workdir, source, evals, exp.layout, mesh=mesh, **kwargs)
    seconds = time.perf_counter() - t0
    trained = int(state.step) - start_step
    timing = {
        "train_seconds": seconds,
        "train_steps": trained,
        "devices": 1 if mesh is None else int(mesh.size),
        "processes": jax.process_count(),
        "examples_per_second": trained * int(config.batch_size) / seconds if trained else None,
    }
    return evaluate_and_report(exp, state, counts, mesh, timing)


def evaluate_and_report(
    exp: Experiment,
    state: train.TrainState,
    counts: np.ndarray | None,
    mesh: jax.sharding.Mesh | None,
    timing: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Test evaluation -> ``results.json``, ``report.md``, ``per_predicate_f1.png``, ``curves.png``
    (every process evaluates its rows; process 0 writes the files)."""
    config = exp.config
    weights = train.resolve_loss_weights(config, counts)
    steps = train.make_steps(config, exp.layout, exp.steps_per_epoch, weights)
    batches: Iterable = batch_source(config, exp.split("test"), eval_batch_size(config), False)(
        None
    )
    if mesh is not None:
        batches = train.shard_batches(mesh, batches)
    t0 = time.perf_counter()
    test = train.evaluate(steps, state, batches, exp.layout.predicates)
    eval_seconds = time.perf_counter() - t0
    log = train.read_metrics(exp.workdir)
    epochs = [r for r in log if r.get("kind") == "epoch"]
    last = {r["split"]: r for r in epochs}
    results = {
        "loss": str(config.loss),
        "title": TITLES[str(config.loss)],
        "test": test,
        "last_epoch": {
            k: {kk: v[kk] for kk in ("epoch", "loss", "overall_f1", "average_f1")}
            for k, v in last.items()
        },  # fmt: skip
        "data_dir": str(exp.data_dir),
        "split_sizes": exp.sizes,
        "domain_hash": exp.meta.get("domain_hash"),
        "label_rule": exp.meta.get("label_rule"),
        "step": int(state.step),
        "timing": {**dict(timing or {}), "test_eval_seconds": eval_seconds},
        "config": json.loads(config.to_json()),
    }
    if not distributed.is_main_process():
        return results
    # not sort_keys: the metrics keep the predicate order of Table I
    (exp.workdir / RESULTS_FILE).write_text(json.dumps(results, indent=1))
    (exp.workdir / REPORT_FILE).write_text(format_report(results), encoding="utf-8")
    title = f"20BN {results['title']}"
    report_lib.plot_per_predicate_f1(
        {results["title"]: test["metrics"]}, exp.workdir / "per_predicate_f1.png", title
    )
    report_lib.plot_curves(log, exp.workdir / "curves.png", title)
    return results


def restore_state(exp: Experiment, step: int | None = None) -> train.TrainState:
    """The TrainState of the checkpoint at ``step`` (default latest) in ``WORKDIR/checkpoints``."""
    template = train.restore_template(exp.config, exp.layout, exp.steps_per_epoch)
    with ckpt_lib.Checkpointer(exp.workdir / "checkpoints", max_to_keep=None, create=False) as c:
        state, _ = c.restore(template, step)
    return jax.device_put(state, jax.local_devices()[0])


def report_only(
    config: ml_collections.ConfigDict, data_dir: str | os.PathLike, workdir: str | os.PathLike
) -> dict[str, Any]:
    """``--mode=report``: the test evaluation and report of the latest checkpoint."""
    exp = Experiment(config, data_dir, os.fspath(workdir))
    counts = None
    if config.loss_weighting == "class_balanced":
        counts = train_label_counts(
            exp.split("train"), exp.layout, exp.workdir / COUNTS_FILE, exp.meta.get("domain_hash")
        )
    timing = None
    if (exp.workdir / RESULTS_FILE).is_file():  # keep the training run's figures
        timing = json.loads((exp.workdir / RESULTS_FILE).read_text()).get("timing")
        if timing:
            timing.pop("test_eval_seconds", None)
    return evaluate_and_report(exp, restore_state(exp), counts, None, timing)


# ---------------------------------------------------------------------------------------
# Qualitative figures


def _choose(source: Sequence, videos: str, count: int) -> list[int]:
    if videos.strip():
        want = [v.strip() for v in videos.split(",") if v.strip()]
        index = {str(source[i]["id"]): i for i in range(len(source))}
        missing = [v for v in want if v not in index]
        if missing:
            some = ", ".join(list(index)[:10])
            raise ValueError(
                f"--config.predict.videos: {missing} not in this split (ids include {some})"
            )
        return [index[v] for v in want]
    count = max(1, min(int(count), len(source)))
    return sorted({int(round(x)) for x in np.linspace(0, len(source) - 1, count)})


def predict_figures(
    config: ml_collections.ConfigDict, data_dir: str | os.PathLike, workdir: str | os.PathLike
) -> list[Path]:
    """``--mode=predict``: Fig. 1-style PNGs of chosen test videos, in ``WORKDIR/predict/``.

    Each figure shows the middle pre and post keyframe (as the training pipeline showed it
    to the network: the predictor's input size) with
    the object boxes, and below each the action's pre / post literals with the restored
    model's probability that the literal holds: green when satisfied, red when not.
    Also writes ``predict/predictions.json``.
    """
    from gp_jax import infer

    exp = Experiment(config, data_dir, os.fspath(workdir))
    ckpt = exp.workdir / "checkpoints"
    step = None if int(config.predict.step) < 0 else int(config.predict.step)
    predictor = infer.Predictor.restore(ckpt, step)
    if predictor.layout.propositions != exp.layout.propositions:
        raise ValueError(f"{ckpt}: the checkpoint's propositions differ from the 20BN domain's")
    source = exp.split(str(config.predict.split))
    if len(source) == 0:
        raise ValueError(f"{exp.data_dir}: split {config.predict.split!r} is empty")
    out = exp.workdir / "predict"
    out.mkdir(parents=True, exist_ok=True)
    # frames as in training: the checkpoint's input size wins over the config's
    size = predictor.input_size or {
        "height": int(config.input.height),
        "width": int(config.input.width),
        "target_height": int(config.input.target_height) or None,
    }
    view = pipeline.PipelineConfig(**size)
    written, dump = [], {}
    for i in _choose(source, str(config.predict.videos), int(config.predict.count)):
        ex = source[i]
        phases = [
            pipeline.phase_view(ex, phase, len(ex[f"{phase}_frames"]) // 2, view)
            for phase in ("pre", "post")
        ]
        images, boxes, present = (np.stack(x) for x in zip(*phases, strict=True))
        probs = predictor.predict_batch(images, boxes, present)  # [2, N]
        lits = literals_of(np.asarray(ex["labels"], bool), probs, exp.layout.propositions)
        vid = str(ex["id"])
        path = out / f"{vid}.png"
        report_lib.plot_keyframes(
            path, images, boxes, present, exp.layout.objects, lits,
            title=f"video {vid}: {ex['action']} (template {int(ex['action_id'])})",
        )  # fmt: skip
        written.append(path)
        dump[vid] = {
            "action": str(ex["action"]),
            "pre": [[t, p, ok] for t, p, ok in lits[0]],
            "post": [[t, p, ok] for t, p, ok in lits[1]],
        }
    (out / "predictions.json").write_text(json.dumps(dump, indent=1, sort_keys=True))
    return written


def run(
    config: ml_collections.ConfigDict,
    data_dir: str | os.PathLike,
    workdir: str | os.PathLike,
    mode: str = "train",
) -> int:
    """The command line's one call: ``mode`` "train" (:func:`train_and_evaluate`), "report"
    (:func:`report_only`) or "predict" (:func:`predict_figures`); prints what it wrote and
    returns the exit status (2: no records, 1: another error named on stderr)."""
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
    step = {"train": train_and_evaluate, "report": report_only, "predict": predict_figures}[mode]
    try:
        result = step(config, data_dir, workdir)
    except MissingRecordsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if mode == "predict":
        print("\n".join(str(p) for p in result))
    else:
        t = result["test"]
        print(
            f"test: Overall F1 {t['overall_f1']:.3f}, Average F1 {t['average_f1']:.3f}, "
            f"accuracy {t['overall_accuracy']:.3f} ({t['num_examples']} videos)"
        )
        print(f"report: {workdir}/{REPORT_FILE}")
    return 0
