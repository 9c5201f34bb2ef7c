"""Train DNF CE or DNF WCE on the records of any domain, and write Table I for it.

The library behind ``python -m experiments.train`` (configs ``configs/dnf_wce.py``,
``configs/dnf_ce.py``)::

    python -m experiments.train --config=configs/dnf_wce.py --config.data_dir=DATA \\
        --workdir runs/mine [--config.KEY=VALUE ...]

The records (``python -m data_prep.build_shards --manifest ...``, or any other build) carry
their domain: propositions, predicates, objects and the network's layout are read from their
metadata, so a user's domain needs no code. Training resumes from the latest checkpoint in
``WORKDIR/checkpoints`` and evaluates on val every epoch; then the test split is evaluated and
``report.md`` (Table I over the domain's predicates), ``per_predicate_f1.png``,
``curves.png`` and ``results.json`` are written. ``--mode=report`` redoes only the test
report. The checkpoints restore with ``gp_jax.infer.Predictor.restore(WORKDIR)`` and
``python -m gp_jax.infer --checkpoint WORKDIR --image F --boxes JSON``.

The 20BN experiment (``gp_jax.envs.twentybn.experiment``) is this one: its
:class:`Experiment` subclass checks the records against the 20BN domain and reports beside
the paper's Table I; training, evaluation, presets and the report format are the ones here.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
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
from gp_jax.pddl.combos import Layout
from gp_jax.train import distributed

LOSSES = ("ce", "wce")
TITLES = {"ce": "DNF CE", "wce": "DNF WCE"}
MODES = ("train", "report")
REPORT_FILE = "report.md"
RESULTS_FILE = report_lib.RESULTS_FILE
COUNTS_FILE = "label_counts.json"


class MissingRecordsError(FileNotFoundError):
    """No usable records at ``config.data_dir``; the message says how to build them."""


# ---------------------------------------------------------------------------------------
# Config


def get_config(loss: str = "wce") -> ml_collections.ConfigDict:
    """DNF CE ("ce") or DNF WCE ("wce") on the records at ``data_dir``, the paper's settings.

    The model, optimizer and schedule are the paper's 20BN ones (ResNet-50 to stride 16,
    frozen, ``backbone_weights`` from a local export; AdamW 1e-4, x0.5 every 4 epochs, clip 1,
    20 epochs; batch 32 for WCE, 16 for CE; WCE weights class-balanced with beta from the
    geometric mean of the training label counts).

    Fields beyond :func:`gp_jax.configs.get_config`:
      data_dir: the records folder (required).
      preset: "paper" (these defaults) or "original" (:func:`original`), as the config file
        was asked for (``FILE:original``); reports state it.
      loss: "ce" or "wce" (sets ``loss_weighting``).
      input.height, input.width, input.target_height: the padded frame size (0: keep).
      data.num_workers: grain decoding processes; data.eval_batch_size (0: batch_size);
        data.eval_frames: the keyframes val and test see (``gp_jax.data.pipeline.EVAL_FRAMES``):
        "first" (default, the original's protocol: the first pre keyframe and the earliest
        stored post keyframe), "all" (every (pre k, post k) pair) or "random" (seeded draw);
        data.train_frames: the training keyframe draw (``gp_jax.data.pipeline.TRAIN_FRAMES``),
        "uniform" or "skewed" (the original's cosine draw).
      sharding: "auto" (split batches over all devices when there are several) or "none".
      distributed: the process group of a multi-host run (``coordinator_address``,
        ``num_processes``, ``process_id``; empty / 0 / -1 read the cluster's environment, see
        :mod:`gp_jax.train.distributed`); one process by default.
    """
    if loss not in LOSSES:
        raise ValueError(f"loss: expected one of {LOSSES}, got {loss!r}")
    config = configs.get_config("paper")
    config.data_dir = ""
    config.preset = "paper"
    config.loss = loss
    config.loss_weighting = "class_balanced" if loss == "wce" else "none"
    config.batch_size = 32 if loss == "wce" else 16
    config.num_epochs = 20
    config.log_every_steps = 50
    config.input = configs.input_config(240, 432, target_height=240)
    config.data = ml_collections.ConfigDict(
        {"num_workers": 0, "eval_batch_size": 0, "eval_frames": "first", "train_frames": "uniform"}
    )
    config.sharding = "auto"
    config.distributed = distributed.config()
    return config


def original(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """The ``original`` preset (``configs/20bn_wce.py:original``, ``configs/dnf_wce.py:original``):
    every training choice of the original code where ours differs, to reproduce Table I as
    closely as it allows.

    * ``absent_objects = "score"``: combinations whose argument has no box are trained and
      scored on zero features;
    * ``model.backbone.batch_norm = "adapted"``: the frozen backbone's BatchNorm runs in
      training mode, its running statistics adapting to the data;
    * ``data.train_frames = "skewed"``: the cosine keyframe draw;
    * ``loss_reduction = "sum"``: the loss summed over the batch;
    * ``data.eval_frames = "first"`` (also our default), batch 16 (CE) / 32 (WCE), 20 epochs.
    """
    config = ml_collections.ConfigDict(config.to_dict())
    config.preset = "original"
    config.absent_objects = "score"
    config.model.backbone.batch_norm = "adapted"
    config.data.train_frames = "skewed"
    config.data.eval_frames = "first"
    config.loss_reduction = "sum"
    config.batch_size = 32 if config.loss == "wce" else 16
    config.num_epochs = 20
    return config


def presets() -> dict[str, Callable[[ml_collections.ConfigDict], ml_collections.ConfigDict]]:
    """A config file's ``FILE:PRESET``: "paper" (the defaults) or "original"
    (:func:`original`), for :func:`gp_jax.configs.variant`."""
    return {"paper": lambda config: config, "original": original}


def quick(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """A CPU-sized run: the ``tiny`` model (random frozen backbone) on 96 x 128 frames for 3
    epochs; its figures say that the pipeline works, not how well the method does. The
    backbone's BatchNorm mode is kept (``:original,quick`` adapts it, as the preset does)."""
    from gp_jax import model as model_lib

    batch_norm = config.model.backbone.get("batch_norm", "frozen")
    config = ml_collections.ConfigDict(config.to_dict())
    config.model_name = "tiny"
    config.model = model_lib.model_config("tiny")
    config.model.backbone.batch_norm = batch_norm
    config.input = configs.input_config(96, 128)
    config.num_epochs = 3
    config.batch_size = 8
    config.learning_rate = 1e-3  # the head learns from scratch
    config.lr_decay_epochs = 2
    config.log_every_steps = 2
    config.checkpoint_max_to_keep = 2
    return config


# ---------------------------------------------------------------------------------------
# Data


def missing_records_message(data_dir: str | os.PathLike, why: str) -> str:
    d = os.fspath(data_dir) or "DIR"
    return (
        f"no records at {d}: {why}.\n"
        "Build them from a manifest of your videos and your PDDL domain:\n"
        "    python -m data_prep.build_shards --manifest MANIFEST.jsonl --domain DOMAIN.pddl "
        f"--problem PROBLEM.pddl --out {d}\n"
        "or try the worked example first: python -m data_prep.make_example --out runs/example "
        "(see BUILD.md), then pass the folder as --config.data_dir."
    )


def check_records(
    data_dir: str | os.PathLike,
    message: Callable[[str], str] | None = None,
) -> dict[str, Any]:
    """The metadata of ``data_dir`` after checking it holds finalized records with a train
    and a test split (``message(why)``: what to tell the user, default
    :func:`missing_records_message`).

    Raises:
      MissingRecordsError: no finalized records, or an empty train or test split.
    """
    path = Path(data_dir)
    message = message or functools.partial(missing_records_message, path)
    if not path.is_dir():
        raise MissingRecordsError(message("the folder does not exist"))
    try:
        meta = records.read_metadata(path)
    except records.RecordError:
        what = "no metadata.json (not a finalized build_shards output)"
        if (path / "build_report.json").is_file():
            what = "build_shards wrote no examples (see build_report.json there)"
        raise MissingRecordsError(message(what)) from None
    sizes = meta.get("split_sizes", {})
    for split in ("train", "test"):
        if not sizes.get(split):
            raise MissingRecordsError(message(f"its {split!r} split is empty (splits: {sizes})"))
    return meta


def layout_of(meta: Mapping[str, Any], where: str = "metadata") -> Layout:
    """The network's layout of the records' domain (every argument combination).

    Raises:
      ValueError: metadata without a layout (records built before it was recorded), or one
        whose propositions differ from the records'.
    """
    if "layout" not in meta:
        raise ValueError(
            f"{where}: no 'layout' (records built before it was recorded); rebuild them with "
            "python -m data_prep.build_shards"
        )
    layout = Layout.from_json(meta["layout"], where=where)
    if list(layout.propositions) != list(meta["propositions"]):
        raise ValueError(f"{where}: the layout's propositions differ from the records'")
    return layout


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
# Devices, weights, restore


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


def check_weights(config: ml_collections.ConfigDict) -> None:
    path = str(config.get("backbone_weights", "") or "")
    if path and not os.path.isfile(path):
        raise FileNotFoundError(
            f"--config.backbone_weights={path}: file not found. Export torchvision's ImageNet "
            "weights once on a machine with torch: python -m gp_jax.model.weights export "
            "--arch resnet50 --out resnet50.safetensors"
        )


def restore_state(exp: Any, step: int | None = None) -> train.TrainState:
    """The TrainState of the checkpoint at ``step`` (default latest) in ``WORKDIR/checkpoints``
    (``exp``: an experiment with ``config``, ``layout``, ``steps_per_epoch``, ``workdir``)."""
    template = train.restore_template(exp.config, exp.layout, exp.steps_per_epoch)
    with ckpt_lib.Checkpointer(exp.workdir / "checkpoints", max_to_keep=None, create=False) as c:
        state, _ = c.restore(template, step)
    return jax.device_put(state, jax.local_devices()[0])


# ---------------------------------------------------------------------------------------
# Training, evaluation, report


class Experiment:
    """The records, their domain's layout and the config of one run.

    An environment's experiment (e.g. 20BN's) subclasses it to check the records against its
    own domain, say how to build them, and write its own report; the training, evaluation
    and report steps below are the same for every domain.
    """

    env = "records"  # the checkpoints' metadata "env"

    def __init__(
        self,
        config: ml_collections.ConfigDict,
        data_dir: str | os.PathLike,
        workdir: str | os.PathLike,
    ) -> None:
        if not os.fspath(data_dir):
            raise MissingRecordsError(missing_records_message("", "no records folder given"))
        self.config = config
        self.data_dir = Path(data_dir)
        self.workdir = Path(workdir)
        self.meta = self.check_records()
        self.layout = self.make_layout()
        self.sizes = dict(self.meta["split_sizes"])

    def missing_records_message(self, why: str) -> str:
        return missing_records_message(self.data_dir, why)

    def check_records(self) -> dict[str, Any]:
        return check_records(self.data_dir, self.missing_records_message)

    def make_layout(self) -> Layout:
        return layout_of(self.meta, f"{self.data_dir / records.METADATA_FILE}")

    def split(self, name: str) -> Sequence:
        return records.open_split(self.data_dir, name)

    @property
    def steps_per_epoch(self) -> int:
        return pipeline.num_batches(self.sizes["train"], int(self.config.batch_size))

    @property
    def title(self) -> str:
        return TITLES[str(self.config.loss)]

    def heading(self) -> str:
        """What the report and plots are titled with: the domain."""
        return str(self.meta.get("domain"))

    def ckpt_metadata(self) -> dict[str, Any]:
        return {
            "domain": self.meta.get("domain"),
            "domain_hash": self.meta.get("domain_hash"),
            "label_rule": self.meta.get("label_rule"),
            "env": self.env,
            "loss": str(self.config.loss),
        }

    def label_counts(self) -> np.ndarray | None:
        """``[2, P]`` training label counts for WCE's weights (None: not weighted)."""
        if self.config.loss_weighting != "class_balanced":
            return None
        cache = self.workdir / COUNTS_FILE
        return train_label_counts(
            self.split("train"), self.layout, cache, self.meta.get("domain_hash")
        )

    def format_report(self, results: Mapping[str, Any]) -> str:
        return report_lib.format_run_report(results, self.heading())


def train_and_evaluate(exp: Experiment) -> dict[str, Any]:
    """Trains (resuming), evaluates on val every epoch, then test; writes the report (joins
    the process group of ``config.distributed`` first, when it names several processes)."""
    config = exp.config
    distributed.initialize(config.get("distributed"))
    check_weights(config)
    exp.workdir.mkdir(parents=True, exist_ok=True)
    counts = exp.label_counts()
    evals = {}
    if exp.sizes.get("val"):
        evals["val"] = batch_source(config, exp.split("val"), eval_batch_size(config), False)
    else:
        print(f"note: {exp.data_dir} has no val examples; no per-epoch validation", file=sys.stderr)
    mesh = make_mesh(config)
    source = batch_source(config, exp.split("train"), int(config.batch_size), True)
    t0 = time.perf_counter()
    start_step = ckpt_lib.latest_step(exp.workdir / "checkpoints") * exp.steps_per_epoch
    with distributed.exit_when_a_peer_is_lost(exp.workdir / "checkpoints"):
        state = train.fit(
            config, exp.workdir, source, evals, exp.layout, mesh=mesh,
            steps_per_epoch=exp.steps_per_epoch, label_counts=counts, metadata=exp.ckpt_metadata(),
        )  # fmt: skip
    seconds = time.perf_counter() - t0
    trained = int(state.step) - start_step
    timing = {
        "train_seconds": seconds,
        "train_steps": trained,
        "devices": 1 if mesh is None else int(mesh.size),
        "processes": jax.process_count(),
        "examples_per_second": trained * int(config.batch_size) / seconds if trained else None,
    }
    with distributed.exit_when_a_peer_is_lost(exp.workdir / "checkpoints"):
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
    test_src = batch_source(config, exp.split("test"), eval_batch_size(config), False)
    batches: Iterable = test_src(None)
    if mesh is not None:
        batches = train.shard_batches(mesh, batches)
    t0 = time.perf_counter()
    test = train.evaluate(steps, state, batches, exp.layout.predicates)
    eval_seconds = time.perf_counter() - t0
    log = train.read_metrics(exp.workdir)
    last = {r["split"]: r for r in log if r.get("kind") == "epoch"}
    results = {
        "loss": str(config.loss),
        "title": exp.title,
        "domain": exp.meta.get("domain"),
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
    (exp.workdir / REPORT_FILE).write_text(exp.format_report(results), encoding="utf-8")
    title = f"{exp.heading()} {results['title']}"
    report_lib.plot_per_predicate_f1(
        {results["title"]: test["metrics"]}, exp.workdir / "per_predicate_f1.png", title
    )
    report_lib.plot_curves(log, exp.workdir / "curves.png", title)
    return results


def report_only(exp: Experiment) -> dict[str, Any]:
    """``--mode=report``: the test evaluation and report of the latest checkpoint."""
    timing = None
    if (exp.workdir / RESULTS_FILE).is_file():  # keep the training run's figures
        timing = json.loads((exp.workdir / RESULTS_FILE).read_text()).get("timing")
        if timing:
            timing.pop("test_eval_seconds", None)
    return evaluate_and_report(exp, restore_state(exp), exp.label_counts(), None, timing)


def run_mode(call: Callable[[], Any], workdir: str | os.PathLike) -> int:
    """Runs one mode of a command line; prints what it wrote and returns the exit status
    (2: no records, 1: another error named on stderr). A mode's result is the run's results
    (its test figures are printed) or a list of the files it wrote."""
    try:
        result = call()
    except MissingRecordsError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if isinstance(result, list):
        print("\n".join(str(p) for p in result))
        return 0
    t = result["test"]
    print(
        f"test: Overall F1 {t['overall_f1']:.3f}, Average F1 {t['average_f1']:.3f}, "
        f"accuracy {t['overall_accuracy']:.3f} ({t['num_examples']} examples)"
    )
    print(f"report: {workdir}/{REPORT_FILE}")
    return 0


def run(config: ml_collections.ConfigDict, workdir: str | os.PathLike, mode: str = "train") -> int:
    """The command line's one call (``mode``: train or report); the exit status."""
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got {mode!r}")
    step = {"train": train_and_evaluate, "report": report_only}[mode]
    return run_mode(lambda: step(Experiment(config, str(config.data_dir), workdir)), workdir)
