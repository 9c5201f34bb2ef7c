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

Every experiment is an :class:`Experiment` with one ``run(config, workdir)``. The 20BN
experiment (``gp_jax.envs.twentybn.experiment``) is this one: its :class:`Records`
subclass checks the records against the 20BN domain and reports beside the paper's Table I;
training, evaluation (test included, through ``fit``'s final evaluators, whose outputs the
calibration and decoded states are scored from) and the report format are the ones here. The
values are in ``configs/records.py``.
"""

from __future__ import annotations

import abc
import contextlib
import functools
import json
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import ml_collections
import numpy as np

from gp_jax import configs, decoding, train
from gp_jax import loss as loss_lib
from gp_jax import report as report_lib
from gp_jax import workdir as workdir_lib
from gp_jax.data import pipeline, records
from gp_jax.pddl.combos import Layout
from gp_jax.pddl.evidence import BoxEvidence
from gp_jax.train import distributed

REPORT_FILE = "report.md"
RESULTS_FILE = report_lib.RESULTS_FILE
COUNTS_FILE = "label_counts.json"


class MissingRecordsError(FileNotFoundError):
    """No usable records at ``config.data_dir``; the message says how to build them."""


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
      records.RecordError: a metadata file is unreadable, wrong, or of an earlier record
        format (:func:`gp_jax.data.records.check_metadata`; the message names it and the
        repair). The shards are checked when their splits open.
    """
    path = Path(data_dir)
    message = message or functools.partial(missing_records_message, path)
    if not path.is_dir():
        raise MissingRecordsError(message("the folder does not exist"))
    if not (path / records.METADATA_FILE).is_file():
        what = "no metadata.json (not a finalized build_shards output)"
        if (path / "build_report.json").is_file():
            what = "build_shards wrote no examples (see build_report.json there)"
        raise MissingRecordsError(message(what))
    broken = records.check_metadata(path)
    if broken:
        raise records.RecordError(str(broken[0]))
    meta = records.read_metadata(path)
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
    return batches_of(distributed.process_shard(cfg), source)


def batches_of(cfg: pipeline.PipelineConfig, source: Sequence) -> train.BatchSource:
    """``epoch -> its batches`` of ``source`` under ``cfg`` (the run's pipeline settings,
    read once: :func:`run_pipeline`)."""
    return lambda epoch: pipeline.epoch_batches(source, epoch, cfg)


def run_pipeline(config: ml_collections.ConfigDict) -> pipeline.PipelineConfig:
    """The run's pipeline settings, read from the config once: the training view (records
    without full states), this process's rows of each batch; ``.evaluation()`` is the view
    of val and test."""
    return distributed.process_shard(pipeline.from_config(config, with_state=False))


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


def make_mesh(
    config: ml_collections.ConfigDict, pipe: pipeline.PipelineConfig | None = None
) -> jax.sharding.Mesh | None:
    """A 1-D mesh ("batch") over every device (of every process), or None for one device /
    sharding off (``pipe``: the run's pipeline settings, whose batch sizes must split over
    the devices; default: read from ``config``)."""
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
    pipe = pipeline.from_config(config) if pipe is None else pipe
    for name, size in (("batch_size", pipe.batch_size), ("eval", pipe.evaluation().batch_size)):
        if int(size) % len(devices):
            raise ValueError(
                f"config.{'data.eval_batch_size' if name == 'eval' else name}={size} does not "
                f"split over {len(devices)} devices; use a multiple of {len(devices)} or "
                "--config.sharding=none"
            )
    return distributed.global_mesh()


def check_weights(config: ml_collections.ConfigDict) -> None:
    path = str(config.get("backbone_weights", "") or "")
    arch = str(config.model.backbone.arch)
    if path and not os.path.isfile(path) and arch.startswith("dinov2"):
        from gp_jax.model.weights import DINOV2_REPOS

        raise FileNotFoundError(
            f"--config.backbone_weights={path}: file not found. Download model.safetensors of "
            f"the Hugging Face {DINOV2_REPOS.get(arch, arch)} repository once."
        )
    if path and not os.path.isfile(path):
        raise FileNotFoundError(
            f"--config.backbone_weights={path}: file not found. Export torchvision's ImageNet "
            "weights once on a machine with torch: python -m gp_jax.model.weights export "
            "--arch resnet50 --out resnet50.safetensors"
        )


# ---------------------------------------------------------------------------------------
# Training, evaluation, report


class Experiment(abc.ABC):
    """The one experiment contract: ``run(config, workdir)`` does the whole experiment the
    config (locked, of the experiment's schema under ``configs/``) describes, writes its
    files into ``workdir`` and returns its results. The records (:class:`RecordsExperiment`),
    20BN, Gridworld and closed-loop experiments are each one; their command lines are shells
    that load the config file and call :func:`main`."""

    name: str = "experiment"

    @abc.abstractmethod
    def run(self, config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> Any:
        """Runs the experiment; its results (a dict, or the list of files it wrote)."""


class Records:
    """The records, their domain's layout and the config of one records run.

    An environment's experiment (e.g. 20BN's) subclasses it to check the records against its
    own domain, say how to build them, and write its own report; the training, evaluation
    and report steps of :class:`RecordsExperiment` are the same for every domain.
    """

    env = "records"  # the checkpoints' metadata "env"

    def __init__(self, config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> None:
        data_dir = os.fspath(config.data_dir)
        if not data_dir:
            raise MissingRecordsError(missing_records_message("", "no records folder given"))
        self.config = config
        self.data_dir = Path(data_dir)
        self.workdir = Path(workdir)
        self.meta = self.check_records()
        self.layout = self.make_layout()
        # what an image's boxes decide for the state decoder (None: nothing)
        self.box_evidence = box_evidence_of(config, self.layout.predicates)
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
        return configs.LOSS_TITLES[str(self.config.loss)]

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
            # the domain text and box evidence: a checkpoint alone decodes states (issue 22)
            "pddl": self.meta.get("pddl"),
            "box_evidence": None if self.box_evidence is None else self.box_evidence.to_dict(),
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

    def clauses(self) -> loss_lib.Clauses | None:
        """The domain's ground axiom clauses that ``config.constraint_weight > 0`` trains
        against (None: a weight of 0), from the environment's domain or the records' own.

        Raises:
          ValueError: a positive weight, and records that carry no domain text.
        """
        if not float(self.config.get("constraint_weight", 0.0)) > 0.0:
            return None
        pddl = getattr(self, "pddl", None)
        if pddl is None:
            from gp_jax.pddl import stored

            where = f"{self.data_dir / records.METADATA_FILE}"
            if not self.meta.get(stored.METADATA_KEY):
                raise ValueError(
                    f"{where}: no domain text, which config.constraint_weight > 0 needs (records "
                    "built before they carried it); rebuild them with python -m "
                    "data_prep.build_shards"
                )
            pddl = stored.pddl_from_metadata(self.meta, self.layout.propositions, where)
        return loss_lib.Clauses.from_pddl(pddl, self.layout.propositions)


def box_evidence_of(
    config: ml_collections.ConfigDict, predicates: Sequence[str]
) -> BoxEvidence | None:
    """``config.box_evidence`` as a :class:`gp_jax.pddl.evidence.BoxEvidence` (None when it
    names no predicate), checked against the records' ``predicates``."""
    be = config.box_evidence
    contact = tuple(p.strip() for p in str(be.contact).split(",") if p.strip())
    visible = str(be.visible).strip() or None
    unknown = [p for p in (visible, *contact) if p is not None and p not in predicates]
    if unknown:
        raise ValueError(
            f"config.box_evidence: {', '.join(map(repr, unknown))} not predicates of the records "
            f"(expected some of {', '.join(predicates)}, or '' for none)"
        )
    if visible is None and not contact:
        return None
    return BoxEvidence(visible, contact, float(be.margin))


def outputs_evaluator(
    source: train.BatchSource, layout: Layout, mesh: jax.sharding.Mesh | None
) -> train.Evaluator:
    """A final evaluator of one split: its record (as a final source's) with the rows' outputs
    of the same pass (:func:`gp_jax.train.evaluate_outputs`) under :data:`train.OUTPUTS`, what
    calibration and decoding score (one process only)."""

    def evaluator(state: train.TrainState, steps: train.Steps) -> dict[str, Any]:
        batches = source(None) if mesh is None else train.shard_batches(mesh, source(None))
        record, rows = train.evaluate_outputs(steps, state, batches, layout.predicates)
        return {**record, train.OUTPUTS: rows}

    return evaluator


def fit_records(recs: Records, train_now: bool = True) -> tuple[train.FitResult, dict[str, Any]]:
    """Trains (resuming; ``train_now=False``: only restores the latest checkpoint), evaluating
    on val every epoch and on test once at the end, all through :func:`gp_jax.train.fit`
    (joins the process group of ``config.distributed`` first, when it names several
    processes). One process keeps the final pass's outputs of test and val (their
    :data:`train.OUTPUTS`), which calibration and decoding score without running the network
    again. Returns fit's result and the run's timing."""
    config = recs.config
    distributed.initialize(config.distributed)
    check_weights(config)
    workdir_lib.prepare(recs.workdir)
    pipe = run_pipeline(config)  # read once: train, val and test views
    evaluation = pipe.evaluation()
    mesh = make_mesh(config, pipe)
    evals = {}
    val = batches_of(evaluation, recs.split("val")) if recs.sizes.get("val") else None
    if val is not None:
        evals["val"] = val
    elif train_now:
        print(
            f"note: {recs.data_dir} has no val examples; no per-epoch validation", file=sys.stderr
        )
    test = batches_of(evaluation, recs.split("test"))
    final_sources: dict[str, train.BatchSource] = {}
    final_evaluators: dict[str, train.Evaluator] = {}
    if jax.process_count() > 1:  # the rows are spread over the hosts: no decoding
        final_sources["test"] = test
    else:
        final_evaluators["test"] = outputs_evaluator(test, recs.layout, mesh)
        if val is not None:  # the calibration's split, at the final state
            final_evaluators["val"] = outputs_evaluator(val, recs.layout, mesh)
    with distributed.exit_when_a_peer_is_lost(recs.workdir / "checkpoints"):
        result = train.fit(
            config, recs.workdir, batches_of(pipe, recs.split("train")), evals, recs.layout,
            mesh=mesh, steps_per_epoch=recs.steps_per_epoch, label_counts=recs.label_counts(),
            metadata=recs.ckpt_metadata(), final_sources=final_sources,
            final_evaluators=final_evaluators, train=train_now, clauses=recs.clauses(),
        )  # fmt: skip
    trained = int(result.state.step) - result.start_step
    timing = {
        "train_seconds": result.train_seconds,
        "train_steps": trained,
        "devices": 1 if mesh is None else int(mesh.size),
        "processes": jax.process_count(),
        "examples_per_second": (
            trained * int(config.batch_size) / result.train_seconds if trained else None
        ),
        "test_eval_seconds": result.final["test"]["seconds"],
    }
    return result, timing


def write_report(
    recs: Records, result: train.FitResult, timing: Mapping[str, Any]
) -> dict[str, Any]:
    """``results.json``, ``report.md``, ``per_predicate_f1.png``, ``curves.png`` from fit's
    result (every process evaluated its rows; process 0 writes the files)."""
    config = recs.config
    test = {k: v for k, v in result.final["test"].items() if k not in ("seconds", train.OUTPUTS)}
    last = {r["split"]: r for r in result.history if r.get("kind") == "epoch"}
    results = {
        "loss": str(config.loss),
        "title": recs.title,
        "domain": recs.meta.get("domain"),
        "test": test,
        "last_epoch": {
            k: {kk: v[kk] for kk in ("epoch", "loss", "overall_f1", "average_f1")}
            for k, v in last.items()
        },  # fmt: skip
        "data_dir": str(recs.data_dir),
        "split_sizes": recs.sizes,
        "domain_hash": recs.meta.get("domain_hash"),
        "label_rule": recs.meta.get("label_rule"),
        "step": int(result.state.step),
        "timing": dict(timing),
        "config": json.loads(config.to_json()),
    }
    if not distributed.is_main_process():
        return results
    outputs = {k: r[train.OUTPUTS] for k, r in result.final.items() if train.OUTPUTS in r}
    results.update(  # calibration, consistent states: from the final pass's outputs
        decoding.records_extras(
            outputs if "test" in outputs else None, recs.layout, recs.meta, recs.workdir,
            recs.heading(), getattr(recs, "pddl", None), recs.box_evidence,
        )
    )  # fmt: skip
    # not sort_keys: the metrics keep the predicate order of Table I
    (recs.workdir / RESULTS_FILE).write_text(json.dumps(results, indent=1))
    report = recs.format_report(results) + decoding.report_section(results)
    (recs.workdir / REPORT_FILE).write_text(report, encoding="utf-8")
    title = f"{recs.heading()} {results['title']}"
    report_lib.plot_per_predicate_f1(
        {results["title"]: test["metrics"]}, recs.workdir / "per_predicate_f1.png", title
    )
    report_lib.plot_curves(result.history, recs.workdir / "curves.png", title)
    return results


def hold_workdir(recs: Records) -> contextlib.AbstractContextManager[Path]:
    """The run's hold on its workdir (:func:`gp_jax.workdir.lock`) from training to report,
    taken after joining the process group, so that process 0 holds it for all."""
    distributed.initialize(recs.config.distributed)
    return workdir_lib.lock(recs.workdir)


def train_and_evaluate(recs: Records) -> dict[str, Any]:
    """``mode=train``: trains (resuming), evaluates on val every epoch, then test; writes the
    report."""
    with hold_workdir(recs):
        result, timing = fit_records(recs)
        return write_report(recs, result, timing)


def report_only(recs: Records) -> dict[str, Any]:
    """``mode=report``: the test evaluation and report of the latest checkpoint (the training
    run's timing is kept from its ``results.json``)."""
    with hold_workdir(recs):
        result, timing = fit_records(recs, train_now=False)
        if (recs.workdir / RESULTS_FILE).is_file():  # a file of the earlier training run
            trained = json.loads((recs.workdir / RESULTS_FILE).read_text()).get("timing")
            if trained:
                timing = {**trained, "test_eval_seconds": timing["test_eval_seconds"]}
        return write_report(recs, result, timing)


class RecordsExperiment(Experiment):
    """``python -m experiments.train``: DNF CE / DNF WCE on the records at
    ``config.data_dir`` (schema ``configs/records.py``); ``config.mode`` "train" or
    "report"."""

    name = "records"
    records_class: type[Records] = Records
    modes: dict[str, Callable[[Any], Any]] = {  # noqa: RUF012 (a fixed table)
        "train": train_and_evaluate,
        "report": report_only,
    }

    def run(self, config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> Any:
        configs.validate(config, self.name)  # before anything is read or written
        return self.modes[str(config.mode)](self.records_class(config, workdir))


def main(experiment: Experiment, config: ml_collections.ConfigDict, workdir: str) -> int:
    """A records command line's one call: runs ``experiment``, prints what it wrote and
    returns the exit status (2: no records or a config value out of its range, 1: another
    error named on stderr, a diverged training run included). A run's result is its results
    (its test figures are printed) or a list of the files it wrote."""
    try:
        result = experiment.run(config, workdir)
    except (MissingRecordsError, configs.ConfigError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except (FileNotFoundError, ValueError, train.NonFiniteLossError) as e:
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


def run(config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> int:
    """The records experiment's exit status for ``config`` (``main(RecordsExperiment(), ...)``)."""
    return main(RecordsExperiment(), config, os.fspath(workdir))
