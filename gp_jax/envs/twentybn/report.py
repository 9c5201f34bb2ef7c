"""The 20BN experiment's report: Table I (``report.md``), the literals of the prediction
figures, and the side-by-side comparison of finished runs (``comparison.md``)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax import report as report_lib

TITLES = {"ce": "DNF CE", "wce": "DNF WCE"}
# Which labelled entries the figures count, by config.absent_objects.
ABSENT_COUNTED = {
    "mask": "whose objects all have a box in the image",
    "score": "of every combination, those with an object without a box scored on zero features",
}
RESULTS_FILE = "results.json"


def format_report(results: Mapping[str, Any]) -> str:
    """report.md: Table I of the test split, the run's facts and its config."""
    test = results["test"]
    cfg = results["config"]
    loss = results["loss"]
    paper = report_lib.PAPER_20BN[loss]
    sizes = results["split_sizes"]
    timing = results.get("timing", {})
    eps = timing.get("examples_per_second")
    lines = [
        f"# 20BN: {results['title']} (test split)",
        "",
        *(f"- {k}: {v}" for k, v in setup_of(results).items()),
        "",
        f"Records `{results['data_dir']}` (train {sizes.get('train')}, val {sizes.get('val')}, "
        f"test {sizes.get('test')} videos), model `{cfg['model_name']}`, "
        f"{cfg['num_epochs']} epochs of batch {cfg['batch_size']} ({results['step']} steps), "
        f"seed {cfg['seed']}. Test: {test['num_examples']} {pairs_of(cfg)}, counted over the "
        f"labelled entries {ABSENT_COUNTED[str(cfg.get('absent_objects', 'mask'))]}.",
        "",
        f"**Overall F1 {test['overall_f1']:.3f}, accuracy {test['overall_accuracy']:.3f}; "
        f"Average F1 {test['average_f1']:.3f}** (paper, {results['title']} on the full data: "
        f"Overall {paper['Overall']:.2f}, Average {paper['Average']:.2f}).",
        "",
        "Dist = the predicate's share of all labelled entries (as the paper's; sums to 1). "
        "Pos. frac. = fraction of the predicate's labelled entries that are positive. Random = "
        "a classifier that says true with probability equal to the Overall Pos. frac. "
        "(expected precision = Pos. frac., recall = that probability). Labels = labelled "
        "entries counted. Average = mean over the predicates with positive labels; Overall = "
        "all entries pooled.",
        "",
        report_lib.format_table_i(
            test["metrics"],
            paper_f1={
                **paper["f1"],
                "Overall": paper["Overall"],
                "Average": paper["Average"],
            },  # fmt: skip
        ),
        "",
        "Plots: `per_predicate_f1.png`, `curves.png`.",
        "",
        "## Last epoch",
        "",
        "| split | epoch | loss | Overall F1 | Average F1 |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for split, r in results.get("last_epoch", {}).items():
        lines.append(
            f"| {split} | {r['epoch']} | {r['loss']:.4f} | {r['overall_f1']:.3f} | "
            f"{r['average_f1']:.3f} |"
        )
    lines += ["", "## Timing", ""]
    if timing.get("train_steps"):
        lines.append(
            f"- training: {timing['train_steps']} steps in {timing['train_seconds']:.1f} s on "
            f"{timing['devices']} device(s), {eps:.2f} examples/s"
        )
    lines += [
        f"- test evaluation: {timing.get('test_eval_seconds', 0.0):.1f} s",
        "",
        *report_lib.config_section(cfg),
    ]
    return "\n".join(lines)


def setup_of(results: Mapping[str, Any]) -> dict[str, str]:
    """The settings that decide what a run's figures mean, as report.md opens with them:
    the preset, label rule and domain hash (of the records), evaluation frames, absent-object
    mode, backbone BatchNorm, training frames, loss reduction and backbone weights. A run
    made before an option existed had what is now its default (the ``paper`` choice)."""
    rule = results.get("label_rule")
    if isinstance(rule, Mapping):
        rule_text = "; ".join(
            f"{k} {', '.join(map(str, v)) if isinstance(v, list | tuple) else v}"
            for k, v in rule.items()
        )
    else:  # results of runs made before the records stated it
        rule_text = "not recorded"
    cfg = results["config"]
    weights = str(cfg.get("backbone_weights") or "")
    data = cfg.get("data", {})
    backbone = cfg.get("model", {}).get("backbone", {})
    return {
        "preset": str(cfg.get("preset", "paper")),
        "label rule": rule_text,
        "domain hash": f"`{results.get('domain_hash')}`",
        "evaluation frames": eval_frames_of(cfg),
        "absent objects": str(cfg.get("absent_objects", "mask")),
        "backbone BatchNorm": str(backbone.get("batch_norm", "frozen"))
        if backbone.get("frozen", True)
        else "trained (trainable backbone)",
        "training frames": str(data.get("train_frames", "uniform")),
        "loss reduction": str(cfg.get("loss_reduction", "mean")),
        "backbone weights": f"`{weights}`" if weights else "none (random init)",
    }


def eval_frames_of(config: Mapping[str, Any]) -> str:
    """The run's ``data.eval_frames``; runs made before the option drew frames at random."""
    return str(config.get("data", {}).get("eval_frames", "random"))


def pairs_of(config: Mapping[str, Any]) -> str:
    """What one evaluated example is, in words, under the run's eval frames."""
    return {
        "first": "videos, each its first pre and earliest stored post keyframe",
        "all": "keyframe pairs (pre k, post k) of the videos",
        "random": "videos, each one seeded random pre and post keyframe",
    }.get(eval_frames_of(config), "examples")


def literals_of(
    labels: np.ndarray, probs: np.ndarray, propositions: Sequence[str]
) -> list[list[report_lib.Literal]]:
    """Per image, the labelled literals with the predicted probability that each holds.

    Args:
      labels: ``[2, 2, N]`` bool (pre | post, pos | neg, N) of the action.
      probs: ``[2, N]`` predicted probabilities of the propositions (NaN: absent argument).

    Returns:
      For pre and post: ``(text, p, satisfied)`` with p the probability of the literal
      (``1 - prob`` for a negative one) and satisfied = p > 0.5 (None where NaN).
    """
    out = []
    for phase in range(2):
        lits: list[report_lib.Literal] = []
        for sign, prefix in ((0, ""), (1, "not ")):
            for n in np.flatnonzero(labels[phase, sign]):
                p = float(probs[phase, n])
                if math.isnan(p):
                    lits.append((f"{prefix}{propositions[n]}", p, None))
                    continue
                q = p if sign == 0 else 1.0 - p
                lits.append((f"{prefix}{propositions[n]}", q, q > 0.5))
        out.append(lits)
    return out


def load_results(workdir: str | Path) -> dict[str, Any]:
    """A run's ``results.json``; ValueError naming the folder and the command to run first."""
    path = Path(workdir) / RESULTS_FILE
    if not path.is_file():
        raise ValueError(
            f"{path}: not found; finish the run first (python -m experiments.20bn_ce or "
            f"20bn_wce --workdir {workdir}, or --mode=report on its checkpoint)"
        )
    try:
        data = json.loads(path.read_text())
        data["test"]["metrics"]
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise ValueError(f"{path}: not a 20BN results file ({e})") from None
    return data


def compare(workdirs: Sequence[str | Path], out: str | Path) -> str:
    """Writes ``out/comparison.md`` and ``out/per_predicate_f1.png``; returns the Markdown."""
    runs = [load_results(w) for w in workdirs]
    titles, summaries, paper = [], {}, {}
    for w, r in zip(workdirs, runs, strict=True):
        title = r.get("title", str(w))
        if title in summaries:
            title = f"{title} ({Path(w).name})"
        titles.append(title)
        summaries[title] = r["test"]["metrics"]
        p = report_lib.PAPER_20BN.get(r.get("loss", ""))
        if p is not None:
            paper[title] = {**p["f1"], "Overall": p["Overall"], "Average": p["Average"]}
    hashes = {r.get("domain_hash") for r in runs}
    sizes = {json.dumps(r.get("split_sizes"), sort_keys=True) for r in runs}
    setups = [setup_of(r) for r in runs]
    lines = [
        "# 20BN: " + " vs ".join(titles) + " (test split)",
        "",
        *(
            f"- {t}: `{w}`, model `{r['config']['model_name']}`, {r['step']} steps, "
            f"Overall F1 {r['test']['overall_f1']:.3f}, Average F1 {r['test']['average_f1']:.3f}"
            for t, w, r in zip(titles, workdirs, runs, strict=True)
        ),
        "",
        "| Setup | " + " | ".join(titles) + " |",
        "| --- |" + " --- |" * len(titles),
        *(
            f"| {k}{' (differs)' if len({s[k] for s in setups}) > 1 else ''} | "
            + " | ".join(s[k] for s in setups)
            + " |"
            for k in setups[0]
        ),
        "",
    ]
    differ = [k for k in setups[0] if len({s[k] for s in setups}) > 1]
    if differ:
        lines += [f"**The runs differ in: {', '.join(differ)}.**", ""]
    if len(hashes) > 1 or len(sizes) > 1:
        lines += [
            "**Warning: the runs used different records or domains** "
            f"(split sizes {sorted(sizes)}); Dist and the random baseline are the first run's.",
            "",
        ]
    lines += [report_lib.format_comparison(summaries, paper_f1=paper), ""]
    text = "\n".join(lines)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "comparison.md").write_text(text, encoding="utf-8")
    report_lib.plot_per_predicate_f1(summaries, out / "per_predicate_f1.png", "20BN test F1")
    return text
