"""The 20BN experiments (paper Sec. V-B, Table I): DNF CE and DNF WCE on Something-Something v2.

The library behind ``python -m experiments.20bn_wce`` and ``python -m experiments.20bn_ce``
(configs ``configs/20bn_wce.py``, ``configs/20bn_ce.py``)::

    python -m experiments.20bn_wce --config.data_dir=DATA --workdir runs/20bn_wce \\
        --config.backbone_weights=resnet50.safetensors [--config.KEY=VALUE ...]
    python -m experiments.20bn_wce --config.data_dir=DATA --workdir runs/20bn_wce --mode=predict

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

from gp_jax import experiment as records_experiment
from gp_jax.data import pipeline, records
from gp_jax.data.listing import id_file_name
from gp_jax.envs.twentybn.report import format_report, literals_of, plot_keyframes
from gp_jax.experiment import MissingRecordsError  # noqa: F401 (its API)
from gp_jax.pddl import stored as stored_pddl
from gp_jax.pddl.combos import Layout


class TwentyBnRecords(records_experiment.Records):
    """The data, domain and config of one 20BN run (shared by the three modes): the
    records, checked against this code's 20BN domain and reported beside the paper's
    Table I."""

    env = "twentybn"

    def __init__(self, config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> None:
        from gp_jax.envs import twentybn

        self.pddl = twentybn.load_pddl()
        super().__init__(config, workdir)

    def missing_records_message(self, why: str) -> str:
        """What to do when ``data_dir`` has no records: build them, or try the sample."""
        d = os.fspath(self.data_dir)
        return (
            f"no 20BN records at {d}: {why}.\n"
            "Build them from Something-Something v2 and the Something-Else boxes:\n"
            f"    python -m data_prep.build_shards --ssv2 SSV2_DIR --boxes BOXES_DIR --out {d}\n"
            "or try the pipeline on a small generated sample first:\n"
            "    python -m data_prep.make_sample --out runs/sample\n"
            "    python -m data_prep.build_shards --ssv2 runs/sample --boxes runs/sample/boxes "
            f"--out {d}\n"
            "then pass that folder as --config.data_dir (see BUILD.md)."
        )

    def check_records(self) -> dict[str, Any]:
        """The metadata of ``data_dir`` after checking it holds usable records of this
        code's 20BN domain.

        Raises:
          MissingRecordsError: no finalized records, or an empty train or test split.
          ValueError: records of another domain.
        """
        meta = super().check_records()
        if list(meta.get("propositions", [])) != list(self.pddl.propositions):
            raise ValueError(
                f"{self.data_dir / records.METADATA_FILE}: the records were built with "
                f"another 20BN domain (domain_hash {meta.get('domain_hash')}, "
                f"{len(meta.get('propositions', []))} propositions; this code has "
                f"{len(self.pddl.propositions)}). Rebuild them with "
                "python -m data_prep.build_shards."
            )
        return meta

    def make_layout(self) -> Layout:
        # every argument combination (16 for hand, a, b, c)
        return Layout.from_pddl(self.pddl)

    def heading(self) -> str:
        return "20BN"

    def ckpt_metadata(self) -> dict[str, Any]:
        meta = {k: v for k, v in super().ckpt_metadata().items() if k != "domain"}
        return {**meta, **stored_pddl.pddl_metadata(self.pddl)}  # the domain text (issue 22)

    def format_report(self, results: dict[str, Any]) -> str:
        return format_report(results)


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


def predict_figures(exp: TwentyBnRecords) -> list[Path]:
    """``--mode=predict``: Fig. 1-style PNGs of chosen test videos, in ``WORKDIR/predict/``.

    Each figure shows the middle pre and post keyframe (as the training pipeline showed it
    to the network: the predictor's input size) with
    the object boxes, and below each the action's pre / post literals with the restored
    model's probability that the literal holds: green when satisfied, red when not.
    Also writes ``predict/predictions.json``.
    """
    from gp_jax import infer

    config = exp.config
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
        plot_keyframes(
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


class TwentyBnExperiment(records_experiment.RecordsExperiment):
    """``python -m experiments.20bn_wce`` / ``20bn_ce``: the records experiment on 20BN records
    (schema ``configs/twentybn.py``); ``config.mode`` "train", "report" or "predict"
    (:func:`predict_figures`)."""

    name = "twentybn"
    records_class = TwentyBnRecords
    modes = {  # noqa: RUF012 (a fixed table)
        **records_experiment.RecordsExperiment.modes,
        "predict": predict_figures,
    }


def run(config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> int:
    """The command line's one call: prints what the run wrote and returns the exit status
    (2: no records, 1: another error named on stderr)."""
    return records_experiment.main(TwentyBnExperiment(), config, os.fspath(workdir))
