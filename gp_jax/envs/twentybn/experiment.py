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
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import ml_collections
import numpy as np

from gp_jax import configs
from gp_jax import experiment as records_experiment
from gp_jax import report as report_lib
from gp_jax.data import pipeline, records
from gp_jax.data.listing import id_file_name
from gp_jax.envs.twentybn.report import format_report, literals_of
from gp_jax.experiment import MissingRecordsError, original, presets  # noqa: F401 (its API)
from gp_jax.pddl.combos import Layout

LOSSES = ("ce", "wce")
MODES = ("train", "report", "predict")
SPLITS = ("train", "val", "test")


# ---------------------------------------------------------------------------------------
# Config


def get_config(loss: str = "wce") -> ml_collections.ConfigDict:
    """The paper's 20BN configuration for ``loss`` ("ce" = DNF CE, "wce" = DNF WCE).

    Model ``paper``: ResNet-50 conv1..layer3 (stride 16), frozen, ImageNet weights from
    ``backbone_weights`` (a local torchvision export, see ``gp_jax.model.weights``), 2048-wide
    head. AdamW 1e-4 (weight decay 0.01), step decay x0.5 every 4 epochs, clip norm 1, 20
    epochs; batch 32 (WCE) or 16 (CE). WCE: class-balanced weights with beta from the
    geometric mean of the training label counts (``cb_beta = -1``).

    The fields are :func:`gp_jax.experiment.get_config`'s (preset, loss, data.*, sharding,
    distributed; 20BN's records folder is the command line's ``--data-dir``), with frames
    padded to 240 x 496 (SSv2: 240 high, <= 494 wide), and:
      predict.videos: comma-separated test video ids for ``--mode=predict`` ("" = spread
        ``predict.count`` over the test split); predict.split; predict.step (-1: latest).
    """
    config = records_experiment.get_config(loss)
    del config.data_dir  # given as --data-dir
    config.input = configs.input_config(240, 496)
    config.predict = ml_collections.ConfigDict(
        {"videos": "", "count": 4, "split": "test", "step": -1}
    )
    return config


def quick(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """The ``--quick`` smoke-run version: the ``tiny`` model on 64 x 128 frames, 2 epochs.

    The tiny backbone is random (no weights file) and frozen, so only the head learns; the
    numbers of such a run say that the pipeline works, not how well the method does. The
    backbone's BatchNorm mode is kept (``:original,quick`` adapts it, as the preset does).
    """
    config = records_experiment.quick(config)
    config.input = configs.input_config(64, 128, target_height=64)
    config.num_epochs = 2
    config.lr_decay_epochs = 1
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
    meta = records_experiment.check_records(path, lambda why: missing_records_message(path, why))
    if list(meta.get("propositions", [])) != list(pddl.propositions):
        raise ValueError(
            f"{path / records.METADATA_FILE}: the records were built with "
            f"another 20BN domain (domain_hash {meta.get('domain_hash')}, "
            f"{len(meta.get('propositions', []))} propositions; this code has "
            f"{len(pddl.propositions)}). Rebuild them with python -m data_prep.build_shards."
        )
    return meta


def layout_of(pddl: Any) -> Layout:
    """The 20BN layout: every argument combination (16 for hand, a, b, c)."""
    return Layout.from_pddl(pddl)


class Experiment(records_experiment.Experiment):
    """The data, domain and config of one 20BN run (shared by the three modes): the
    records experiment, checked against this code's 20BN domain and reported beside the
    paper's Table I."""

    env = "twentybn"

    def __init__(
        self, config: ml_collections.ConfigDict, data_dir: str | os.PathLike, workdir: str
    ) -> None:
        from gp_jax.envs import twentybn

        self.pddl = twentybn.load_pddl()
        super().__init__(config, data_dir, workdir)

    def check_records(self) -> dict[str, Any]:
        return check_records(self.data_dir, self.pddl)

    def make_layout(self) -> Layout:
        return layout_of(self.pddl)

    def heading(self) -> str:
        return "20BN"

    def ckpt_metadata(self) -> dict[str, Any]:
        return {k: v for k, v in super().ckpt_metadata().items() if k != "domain"}

    def format_report(self, results: dict[str, Any]) -> str:
        return format_report(results)


def train_and_evaluate(
    config: ml_collections.ConfigDict, data_dir: str | os.PathLike, workdir: str | os.PathLike
) -> dict[str, Any]:
    """Trains (resuming), evaluates on val every epoch, then test; writes the report."""
    return records_experiment.train_and_evaluate(Experiment(config, data_dir, os.fspath(workdir)))


def report_only(
    config: ml_collections.ConfigDict, data_dir: str | os.PathLike, workdir: str | os.PathLike
) -> dict[str, Any]:
    """``--mode=report``: the test evaluation and report of the latest checkpoint."""
    return records_experiment.report_only(Experiment(config, data_dir, os.fspath(workdir)))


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
        path = out / id_file_name(vid, ".png")  # an id is no path: `../x` stays in predict/
        report_lib.plot_keyframes(
            path, images, boxes, present, exp.layout.objects, lits,
            title=f"video {vid}: {ex['action']} (template {int(ex['action_id'])})",
        )  # fmt: skip
        written.append(path)
        dump[vid] = {
            "figure": path.name,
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
    return records_experiment.run_mode(lambda: step(config, data_dir, workdir), workdir)
