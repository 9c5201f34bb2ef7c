"""The Gridworld experiment (paper Sec. V-A, Fig. 5): full vs partial labels.

The models are trained on the same sampled actions and tested on the same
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
  as in the paper;
* ``dnf_ce_constraint``: DNF CE plus the constraint loss (`gp_jax.loss.constraint_loss`,
  weight ``config.dnf_ce_constraint_weight``; the other models train with
  ``config.constraint_weight``, 0 by default): every image is also trained on the domain's
  ground axiom clauses, which need no label.

The DNF models but ``dnf_ce_unshared`` share static literals across their training examples
(`Pddl.share_static`): every scene shows the same problem, whose layout
(which key matches which lock, what the door connects) no action changes, so
``matches(door_key, door)``, labelled where the key unlocks the door, is known in
every scene. This uses the action labels only, never the full states or the
problem's ``:init``; ``dnf_ce_unshared`` measures what it buys.

`GridworldExperiment().run(config, workdir)` generates the data when it is missing, trains
each model with one `gp_jax.train.fit` call (checkpoints, metrics.jsonl, TensorBoard,
resume; the F1 curve on the first test actions is its per-epoch evaluator, the full test
split its final one, both scoring against the full states with the run's own eval step,
:func:`state_scores`; the final one also keeps the rows' outputs, which the thresholded,
enumerated and decoded states are scored from, `gp_jax.envs.gridworld.decoded`), and writes
``report.md`` and ``f1.png`` (`gp_jax.envs.gridworld.report`). The values are in
``configs/gridworld.py``; the pipeline's settings are read from them once per run.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import ml_collections
import numpy as np

from gp_jax import calibration, configs, train
from gp_jax import checkpoint as ckpt_lib
from gp_jax import loss as loss_lib
from gp_jax import metrics as metrics_lib
from gp_jax import workdir as workdir_lib
from gp_jax.data import pipeline, records
from gp_jax.envs.gridworld import BOX_EVIDENCE, dataset, load_pddl
from gp_jax.envs.gridworld import decoded as decoded_lib
from gp_jax.envs.gridworld.report import MODEL_TITLES, format_report, plot_curves
from gp_jax.experiment import Experiment
from gp_jax.pddl import Pddl
from gp_jax.pddl import stored as stored_pddl
from gp_jax.pddl.combos import Layout

MODELS = tuple(MODEL_TITLES)
SHARED = ("dnf_ce", "half_dnf", "dnf_wce", "dnf_ce_constraint")  # static literals shared
CONSTRAINED = ("dnf_ce_constraint",)  # trained with config.dnf_ce_constraint_weight


# ---------------------------------------------------------------------------------------
# Data


def selected_layout(pddl: Pddl) -> Layout:
    """The domain layout with only the argument combinations some proposition uses.

    With the ternary ``connects`` the full table has 585 combinations of 9 objects, of which
    the 40 propositions use 33; the network computes only those.
    """
    return Layout.from_pddl(pddl).select()


def image_size(config: ml_collections.ConfigDict) -> int:
    """The side of the square renderings, ``config.input.height`` (= ``input.width``, as
    the Gridworld schema requires: :func:`gp_jax.configs.validate`)."""
    return int(config.input.height)


def data_dir_for(config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> Path:
    """``config.data_dir``, or the generated data's folder under ``workdir``."""
    if config.data_dir:
        return Path(config.data_dir)
    g = config.generate
    return Path(workdir) / f"data-{g.train}-{g.test}-{image_size(config)}px-seed{g.seed}"


def ensure_data(config: ml_collections.ConfigDict, out: Path) -> dict[str, Any]:
    """Metadata of the experiment's data at ``out``, generating the records first if they are
    missing; ``generation_seconds`` is the generation's time (None: unknown)."""
    d = config.generate
    size = image_size(config)
    want = {"train": d.train, "train_extra": d.train, "test": d.test}
    val = {"val": int(d.val)} if d.val else {}  # extra data: the other splits stay as they are
    try:
        meta = records.read_metadata(out)
    except records.RecordError:
        meta = None
    gen = out / "generation.json"
    if meta is not None:
        have = dict(meta.get("split_sizes") or {})
        core = {k: have.get(k) for k in want if k in have}
        if core != want or meta.get("image_size") != size:
            raise ValueError(
                f"{out} holds other Gridworld data (splits {meta.get('split_sizes')}, "
                f"{meta.get('image_size')} px); expected {want}, {size} px. "
                "Remove it or set --config.data_dir elsewhere."
            )
        seconds = json.loads(gen.read_text())["seconds"] if gen.is_file() else None
        if val and have.get("val") != val["val"]:  # records made before the val split
            t0 = time.perf_counter()
            meta = dataset.add_splits(out, val, progress=bool(config.progress))
            if seconds is not None:
                seconds += time.perf_counter() - t0
                gen.write_text(json.dumps({"seconds": seconds}), encoding="utf-8")
        return {**meta, "generation_seconds": None if seconds is None else float(seconds)}
    t0 = time.perf_counter()
    meta = dataset.build(
        out, {**want, **val}, seed=d.seed, size=size, progress=bool(config.progress)
    )
    meta["generation_seconds"] = time.perf_counter() - t0
    with open(gen, "w", encoding="utf-8") as f:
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


def _source(cfg: pipeline.PipelineConfig, examples: Sequence[dict]) -> train.BatchSource:
    """A `train.BatchSource`: epoch -> its batches under ``cfg``, decoded in a thread ahead
    of the steps."""
    return lambda epoch: pipeline.prefetch(pipeline.epoch_batches(examples, epoch, cfg))


# ---------------------------------------------------------------------------------------
# Training and evaluation


def _model_config(config: ml_collections.ConfigDict, mode: str) -> ml_collections.ConfigDict:
    """A locked copy of ``config`` with the loss weighting and constraint weight of ``mode``,
    validated (a caller of :func:`train_model` may pass any config)."""
    c = ml_collections.ConfigDict(config.to_dict())
    c.loss_weighting = "class_balanced" if mode == "dnf_wce" else "none"
    if mode in CONSTRAINED:
        c.constraint_weight = float(config.dnf_ce_constraint_weight)
    return configs.lock(configs.validate(c, GridworldExperiment.name))


def state_scores(
    source: train.BatchSource, layout: Layout, changeable: np.ndarray, outputs: bool = False
) -> train.Evaluator:
    """The evaluator of the scores against the full states (``config.eval_target = "state"``):
    ``evaluate`` with the run's steps over ``source``, summarized over all N propositions
    (``test``) and over the ``changeable`` ones (bool [N], ``test_changeable``), with the
    per-proposition ``confusion`` ({"tp", "fp", "fn", "tn"} lists [N]); ``outputs``: with
    the rows' outputs of the same pass too (:func:`gp_jax.train.evaluate_outputs`, under
    ``train.OUTPUTS``: kept by fit, not logged)."""

    def evaluator(state: train.TrainState, steps: train.Steps) -> dict[str, Any]:
        if outputs:
            record, rows = train.evaluate_outputs(steps, state, source(None), layout.predicates)
        else:
            record, rows = train.evaluate(steps, state, source(None), layout.predicates), None
        confusion = {k: np.asarray(v, np.int64) for k, v in record["proposition_counts"].items()}
        out = {
            "test": summarize_confusion(confusion, layout),
            "test_changeable": summarize_confusion(confusion, layout, changeable),
            "confusion": {k: v.tolist() for k, v in confusion.items()},
        }
        if rows is not None:
            out[train.OUTPUTS] = rows
        return out

    return evaluator


# the labels a model's calibration is fitted on: its training split's kind (full states,
# the actions' own labels, or those shared across the split's examples)
_VAL_LABELS = {"oracle": "oracle", "dnf_ce_unshared": "dnf_ce_unshared"}


def row_outputs(source: train.BatchSource, layout: Layout) -> train.Evaluator:
    """A final evaluator of a split's rows' outputs (:func:`gp_jax.train.evaluate_outputs`,
    under ``train.OUTPUTS``) and its scores against the full states (all propositions)."""

    def evaluator(state: train.TrainState, steps: train.Steps) -> dict[str, Any]:
        record, rows = train.evaluate_outputs(steps, state, source(None), layout.predicates)
        record.pop("proposition_counts", None)
        return {**record, train.OUTPUTS: rows}

    return evaluator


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
    pipe: pipeline.PipelineConfig | None = None,
    val_examples: Sequence[dict] = (),
) -> dict[str, Any]:
    """Trains one model (resuming if interrupted) with one :func:`gp_jax.train.fit` call,
    scoring the first ``curve_examples`` test actions after each epoch (the F1 curve) and the
    whole test split at the end, both with :func:`state_scores`; the thresholded, enumerated
    and decoded states are scored from the final pass's outputs, calibrated by
    ``config.calibration`` fitted on the final pass over ``val_examples`` against
    ``config.calibration_fit`` (none: uncalibrated) and stored in the latest checkpoint.

    Scores are against the full states, over all N propositions and over the ``changeable``
    ones (bool [N]). ``pipe``: the run's pipeline settings (default: read from ``config``).
    """
    c = _model_config(config, mode)
    if pipe is None:
        pipe = pipeline.from_config(c, shuffle=True, with_state=True)
    view = LabelledView(train_examples, mode, extra_examples)
    steps_per_epoch = pipeline.num_batches(len(view), pipe.batch_size)
    train_labels = view.labels()  # [E, 2, 2, N]
    counts = None
    if c.loss_weighting == "class_balanced":
        counts = loss_lib.label_counts(train_labels, layout.prop_predicate, layout.num_predicates)
    evaluation = pipe.evaluation()
    curve_scores = state_scores(
        _source(evaluation, test_examples[: int(c.curve_examples)]), layout, changeable
    )

    def curve(state: train.TrainState, steps: train.Steps) -> dict[str, float]:
        scores = curve_scores(state, steps)
        return {
            "f1": scores["test"]["overall_f1"],
            "f1_changeable": scores["test_changeable"]["overall_f1"],
        }

    final_evaluators = {
        "test": state_scores(_source(evaluation, test_examples), layout, changeable, True)
    }
    if len(val_examples):
        val = LabelledView(val_examples, _VAL_LABELS.get(mode, "dnf_ce"))
        final_evaluators["val"] = row_outputs(_source(evaluation, val), layout)
    result = train.fit(
        c,
        workdir,
        _source(pipe, view),
        {},
        layout,
        steps_per_epoch=steps_per_epoch,
        label_counts=counts,
        metadata=dict(metadata),
        evaluators={"curve": curve},
        final_evaluators=final_evaluators,
        clauses=loss_lib.Clauses.from_pddl(load_pddl(), layout.propositions)
        if c.constraint_weight > 0
        else None,
    )
    final = result.final["test"]
    val_out = result.final["val"][train.OUTPUTS] if "val" in result.final else None
    cal, temps, biases = decoded_lib.calibrate(
        layout, val_out, final[train.OUTPUTS], changeable, str(c.calibration),
        str(c.calibration_fit),
    )  # fmt: skip
    if val_out is not None:  # what the checkpoint predicts with (gp_jax.infer.Predictor)
        ckpt_lib.update_metadata(
            workdir / "checkpoints",
            {
                calibration.METADATA_KEY: cal.get("temperatures"),
                calibration.BIAS_KEY: cal.get("biases"),
            },
        )
    confusion = final["confusion"]
    train_records = result.epochs("train")
    # thresholded, enumerated and decoded states (docs/design.md section 8), from the outputs
    # of the final test pass
    t0 = time.perf_counter()
    decoded = decoded_lib.evaluate(
        load_pddl(), layout, final[train.OUTPUTS], changeable, temps, biases
    )
    decode_seconds = time.perf_counter() - t0
    errors = {
        name: {"fp": int(confusion["fp"][n]), "fn": int(confusion["fn"][n])}
        for n, name in enumerate(layout.propositions)
        if confusion["fp"][n] or confusion["fn"][n]
    }
    out = {
        "model": mode,
        "test": final["test"],
        "test_changeable": final["test_changeable"],
        "test_errors": errors,
        "train": train_records[max(train_records)] if train_records else None,
        "curve": [
            {
                "epoch": r["epoch"],
                "f1": r["f1"],
                "f1_changeable": r["f1_changeable"],
                "train_seconds": train_records[r["epoch"]]["seconds"],
            }
            for r in result.epochs("curve").values()
        ],
        # Training time of every epoch, over all runs that trained it.
        "train_seconds": sum(r["seconds"] for r in train_records.values()),
        "eval_seconds": final["seconds"],
        "decoded": decoded,
        "decode_seconds": decode_seconds,
        "calibration": cal,
        "train_actions": len(view) * (2 if mode == "half_dnf" else 1),
        "train_images": 2 * len(view),
        "labels_per_image": float(train_labels.any(axis=2).sum() / max(1, 2 * len(view))),
    }
    with open(workdir / "result.json", "w", encoding="utf-8") as f:
        json.dump(out, f, indent=1, sort_keys=True)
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


class GridworldExperiment(Experiment):
    """``python -m experiments.gridworld`` (schema ``configs/gridworld.py``): data (generated
    if missing), every model of ``config.models``, ``report.md``, ``f1.png``,
    ``results.json``; returns the summary."""

    name = "gridworld"

    def run(self, config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> dict[str, Any]:
        configs.validate(config, self.name)  # before anything is written
        # held for the whole run (data, every model, the report); each model's fit holds
        # its own models/<name> too
        with workdir_lib.lock(workdir) as path:
            return self._run(config, path)

    def _run(self, config: ml_collections.ConfigDict, workdir: Path) -> dict[str, Any]:
        t_start = time.perf_counter()
        models = [m.strip() for m in str(config.models).split(",") if m.strip()]
        data_dir = data_dir_for(config, workdir)
        meta = ensure_data(config, data_dir)
        pddl = load_pddl()
        if meta["propositions"] != list(pddl.propositions):
            raise ValueError(f"{data_dir}: made with another Gridworld domain; remove it")
        layout = selected_layout(pddl)
        changeable = np.asarray(meta["changeable"], bool)  # what actions can change: perceived
        train_examples = load_split(data_dir, "train")
        extra_examples = load_split(data_dir, "train_extra")
        test_examples = load_split(data_dir, "test")
        # the calibration's split (ensure_data made it generate.val long)
        val_examples = load_split(data_dir, "val") if config.generate.val else []
        ckpt_meta = {
            "domain_hash": meta["domain_hash"],
            "label_rule": meta.get("label_rule", pddl.label_rule),
            "env": "gridworld",
            # the domain text and box evidence: a checkpoint alone decodes states
            **stored_pddl.pddl_metadata(pddl),
            "box_evidence": BOX_EVIDENCE.to_dict(),
        }
        # the pipeline's settings, read once: the models differ only in their loss weighting
        pipe = pipeline.from_config(config, shuffle=True, with_state=True)
        results = {}
        for mode in models:
            results[mode] = train_model(
                config, mode, workdir / "models" / mode, train_examples, extra_examples,
                test_examples, layout, changeable, ckpt_meta, pipe, val_examples,
            )  # fmt: skip
        summary = {
            "models": results,
            "data": {
                "dir": str(data_dir),
                "split_sizes": meta["split_sizes"],
                "sampler": meta.get("sampler"),
                "generation_seconds": meta["generation_seconds"],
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
        report = format_report(summary) + decoded_lib.report_section(results, MODEL_TITLES)
        (workdir / "report.md").write_text(report, encoding="utf-8")
        return summary


def run(config: ml_collections.ConfigDict, workdir: str | os.PathLike) -> dict[str, Any]:
    """``GridworldExperiment().run(config, workdir)``."""
    return GridworldExperiment().run(config, workdir)
