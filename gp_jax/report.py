"""Reports of a predicate classifier: the paper's Table I, per-predicate F1 bars and training
curves (an environment's own figures, such as 20BN's keyframes, live with the environment).

Everything here works on host data: a *summary* is the output of
:func:`gp_jax.metrics.summarize` (``{predicate: {"precision", "recall", "f1", "accuracy",
"dist", "support", "count"}}`` plus ``"Overall"`` and ``"Average"``), as found in the
``metrics`` entry of :func:`gp_jax.train.evaluate`'s record and in ``metrics.jsonl``.

Table I (Migimatsu & Bohg, ICRA 2022) has, per predicate, the label distribution
``Dist`` (the predicate's share of all labelled test entries: the column sums to 1 and
Overall is 1) and precision, recall and F1, then the *Average* (macro, over predicates with
positive labels) and *Overall* (micro, all entries pooled) rows. Ours adds ``Pos. frac.``,
the fraction of a predicate's labelled entries that are positive (the summaries' ``dist``
key). The *random baseline* is a classifier that says "true" with probability q = the
Overall positive fraction, independently of the image: on a predicate whose positive
fraction is d its expected precision is d, its recall q and its F1 ``2 d q / (d + q)``;
pooled over all entries its precision, recall and F1 all equal q (the paper: "a random
classifier that says true 36% of the time gets 0.36").

Plots are PNG files written with matplotlib's Agg backend (no display needed).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "format_comparison",
    "format_run_report",
    "format_table_i",
    "label_share",
    "plot_curves",
    "plot_per_predicate_f1",
    "predicate_names",
    "random_baseline",
    "setup_of",
    "summary_from_predictions",
]

RESERVED = ("Overall", "Average")


def predicate_names(summary: Mapping[str, Mapping[str, float]]) -> list[str]:
    """The predicates of a summary, in its order, without the Overall/Average rows."""
    return [k for k in summary if k not in RESERVED]


def summary_from_predictions(
    probs: np.ndarray,
    labels: np.ndarray,
    prop_predicate: np.ndarray,
    predicates: Sequence[str],
    threshold: float = 0.5,
) -> dict[str, dict[str, float]]:
    """A summary from per-example predicted probabilities and partial labels.

    Counted like training's evaluation (:func:`gp_jax.metrics.counts_from_labels`): an entry
    counts when it is labelled (pos or neg) and its probability is not NaN (an absent object).

    Args:
      probs: ``[E, 2, N]`` float probabilities (pre, post) of each proposition; NaN = no
        prediction.
      labels: ``[E, 2, 2, N]`` bool (pre | post, pos | neg, N).
      prop_predicate: ``[N]`` int predicate index of each proposition.
      predicates: P predicate names.
      threshold: a proposition is predicted true when its probability is > threshold.
    """
    from gp_jax import metrics

    probs = np.asarray(probs, np.float64)
    labels = np.asarray(labels, bool)
    if probs.ndim != 3 or labels.shape != (*probs.shape[:2], 2, probs.shape[2]):
        raise ValueError(
            f"summary_from_predictions: probs [E, 2, N] and labels [E, 2, 2, N] expected, "
            f"got {probs.shape} and {labels.shape}"
        )
    known = ~np.isnan(probs)
    scores = np.where(known, probs - threshold, -1.0)  # > 0 exactly when predicted true
    counts = metrics.counts_from_labels(
        scores, labels, np.asarray(prop_predicate), len(predicates), entry_mask=known
    )
    return metrics.summarize(counts, list(predicates))


def label_share(summary: Mapping[str, Mapping[str, float]], key: str) -> float | None:
    """Table I's Dist of row ``key``: its labelled entries over all labelled entries (the
    predicates' shares sum to 1, Overall is 1); None for the Average row (a mean of shares
    says nothing) and when nothing is labelled."""
    total = int(summary["Overall"]["count"])
    if key == "Average" or total == 0:
        return None
    return int(summary[key]["count"]) / total


def random_baseline(summary: Mapping[str, Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """Expected scores of a classifier that says "true" with probability q = the Overall
    positive fraction (the summary's ``dist``).

    Returns ``{predicate: {"precision", "recall", "f1"}}`` plus ``"Overall"`` (all = q) and
    ``"Average"`` (means over the predicates with positive labels, as the Average row).
    """
    q = float(summary["Overall"]["dist"])
    out: dict[str, dict[str, float]] = {}
    supported = []
    for name in predicate_names(summary):
        d = float(summary[name]["dist"])
        f1 = 2 * d * q / (d + q) if d + q > 0 else 0.0
        out[name] = {"precision": d, "recall": q, "f1": f1}
        if summary[name]["support"] > 0:
            supported.append(out[name])
    out["Overall"] = {"precision": q, "recall": q, "f1": q}
    out["Average"] = {
        k: float(np.mean([r[k] for r in supported])) if supported else 0.0
        for k in ("precision", "recall", "f1")
    }
    return out


def _f(x: float | None, digits: int = 2) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.{digits}f}"


def _shown(s: Mapping[str, float]) -> dict[str, Any]:
    """The cells of a row as shown: "-" (None) where a score is undefined.

    No labelled entries: nothing is defined; no positive labels: recall and F1 are not
    (``gp_jax.metrics`` counts them as 0, and the Average leaves such predicates out).
    """
    out: dict[str, Any] = dict(s)
    if s["count"] == 0:
        for k in ("dist", "precision", "recall", "f1"):
            out[k] = None
    elif s["support"] == 0:
        out["recall"] = out["f1"] = None
    return out


def format_table_i(
    summary: Mapping[str, Mapping[str, float]],
    paper_f1: Mapping[str, float] | None = None,
    digits: int = 2,
) -> str:
    """The paper's Table I for one run, as Markdown.

    Columns: predicate, Dist (share of the labelled entries, :func:`label_share`), Pos.
    frac. (fraction of the row's labelled entries that are positive), P, R, F1, the random
    baseline's F1, the number of labelled entries, and (if ``paper_f1`` is given,
    ``{predicate | "Overall" | "Average": F1}``) the paper's F1. Rows: every predicate, then
    Average and Overall, then the random baseline.
    """
    rnd = random_baseline(summary)
    head = ["Predicate", "Dist", "Pos. frac.", "P", "R", "F1", "Random F1", "Labels"]
    if paper_f1 is not None:
        head.append("Paper F1")
    lines = [
        "| " + " | ".join(head) + " |",
        "| --- |" + " ---: |" * (len(head) - 1),
    ]

    def row(label: str, key: str) -> str:
        s = _shown(summary[key])
        cells = [
            label,
            _f(label_share(summary, key), digits),
            _f(s["dist"], digits),
            _f(s["precision"], digits),
            _f(s["recall"], digits),
            _f(s["f1"], digits),
            _f(rnd[key]["f1"] if s["dist"] is not None else None, digits),
            str(int(s["count"])),
        ]
        if paper_f1 is not None:
            cells.append(_f(paper_f1.get(key), digits))
        return "| " + " | ".join(cells) + " |"

    for name in predicate_names(summary):
        lines.append(row(name, name))
    lines.append(row("**Average**", "Average"))
    lines.append(row("**Overall**", "Overall"))
    r = rnd["Overall"]
    cells = [
        "*Random*",
        "",
        _f(summary["Overall"]["dist"], digits),
        _f(r["precision"], digits),
        _f(r["recall"], digits),
        _f(r["f1"], digits),
        "",
        "",
    ]
    if paper_f1 is not None:
        cells.append(_f(0.36, digits))
    lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_comparison(
    summaries: Mapping[str, Mapping[str, Mapping[str, float]]],
    paper_f1: Mapping[str, Mapping[str, float]] | None = None,
    digits: int = 2,
) -> str:
    """Table I with several runs side by side (e.g. ``{"DNF CE": s_ce, "DNF WCE": s_wce}``).

    Dist, Pos. frac. and the random baseline come from the first run (runs on the same test
    split have the same labels). ``paper_f1`` maps a run's title to the paper's ``{predicate: F1}``.
    """
    if not summaries:
        raise ValueError("format_comparison: no runs")
    titles = list(summaries)
    first = summaries[titles[0]]
    names = predicate_names(first)
    for t in titles[1:]:
        if predicate_names(summaries[t]) != names:
            raise ValueError(
                f"format_comparison: runs {titles[0]!r} and {t!r} have different predicates"
            )
    rnd = random_baseline(first)
    paper_f1 = paper_f1 or {}
    head = ["Predicate", "Dist", "Pos. frac."]
    for t in titles:
        head += [f"{t} P", f"{t} R", f"{t} F1"]
    head.append("Random F1")
    paper_titles = [t for t in titles if t in paper_f1]
    head += [f"Paper {t} F1" for t in paper_titles]
    lines = [
        "| " + " | ".join(head) + " |",
        "| --- |" + " ---: |" * (len(head) - 1),
    ]
    for label, key in [(n, n) for n in names] + [
        ("**Average**", "Average"),
        ("**Overall**", "Overall"),
    ]:
        cells = [label, _f(label_share(first, key), digits), _f(_shown(first[key])["dist"], digits)]
        for t in titles:
            s = _shown(summaries[t][key])
            cells += [_f(s["precision"], digits), _f(s["recall"], digits), _f(s["f1"], digits)]
        cells.append(_f(rnd[key]["f1"] if first[key]["count"] else None, digits))
        cells += [_f(paper_f1[t].get(key), digits) for t in paper_titles]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# Plots


def config_section(config: Mapping[str, Any]) -> list[str]:
    """The "## Config" section of a Markdown report: the run's config as JSON."""
    return ["## Config", "", "```json", json.dumps(config, indent=1, sort_keys=True), "```", ""]


# ---------------------------------------------------------------------------------------
# A training run's report.md

RESULTS_FILE = "results.json"  # a training run's results (gp_jax.experiment)
# Which labelled entries the figures count, by config.absent_objects.
ABSENT_COUNTED = {
    "mask": "whose objects all have a box in the image",
    "score": "of every combination, those with an object without a box scored on zero features",
}


def format_run_report(
    results: Mapping[str, Any], heading: str, paper: Mapping[str, Any] | None = None
) -> str:
    """report.md of a training run: its setup, Table I of the test split, the last epoch,
    timing and config.

    Args:
      results: the run's ``results.json`` (``gp_jax.experiment.evaluate_and_report``).
      heading: what the report is of (the domain, e.g. "20BN").
      paper: published figures to show beside ours (``{"f1": {predicate: F1}, "Overall",
        "Average"}``, e.g. ``gp_jax.envs.twentybn.paper.PAPER_20BN[loss]``), or None.
    """
    test, cfg, sizes = results["test"], results["config"], results["split_sizes"]
    timing = results.get("timing", {})
    overall = (
        f"**Overall F1 {test['overall_f1']:.3f}, accuracy {test['overall_accuracy']:.3f}; "
        f"Average F1 {test['average_f1']:.3f}**"
    )
    paper_f1 = None
    if paper is not None:
        overall += (
            f" (paper, {results['title']} on the full data: Overall {paper['Overall']:.2f}, "
            f"Average {paper['Average']:.2f})"
        )
        paper_f1 = {**paper["f1"], "Overall": paper["Overall"], "Average": paper["Average"]}
    lines = [
        f"# {heading}: {results['title']} (test split)",
        "",
        *(f"- {k}: {v}" for k, v in setup_of(results).items()),
        "",
        f"Records `{results['data_dir']}` (train {sizes.get('train')}, val {sizes.get('val')}, "
        f"test {sizes.get('test')} videos), model `{cfg['model_name']}`, "
        f"{cfg['num_epochs']} epochs of batch {cfg['batch_size']} ({results['step']} steps), "
        f"seed {cfg['seed']}. Test: {test['num_examples']} {pairs_of(cfg)}, counted over the "
        f"labelled entries {ABSENT_COUNTED[str(cfg.get('absent_objects', 'mask'))]}.",
        "",
        overall + ".",
        "",
        "Dist = the predicate's share of all labelled entries (as the paper's; sums to 1). "
        "Pos. frac. = fraction of the predicate's labelled entries that are positive. Random = "
        "a classifier that says true with probability equal to the Overall Pos. frac. "
        "(expected precision = Pos. frac., recall = that probability). Labels = labelled "
        "entries counted. Average = mean over the predicates with positive labels; Overall = "
        "all entries pooled.",
        "",
        format_table_i(test["metrics"], paper_f1=paper_f1),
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
            f"{timing['devices']} device(s), {timing['examples_per_second']:.2f} examples/s"
        )
    lines += [
        f"- test evaluation: {timing.get('test_eval_seconds', 0.0):.1f} s",
        "",
        *config_section(cfg),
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
            f"{k} {(', '.join(map(str, v)) or 'none') if isinstance(v, list | tuple) else v}"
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


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_per_predicate_f1(
    summaries: Mapping[str, Mapping[str, Mapping[str, float]]],
    path: str | os.PathLike,
    title: str = "Test F1 per predicate",
) -> None:
    """A bar chart of F1 per predicate (one bar per run), the random baseline as ticks."""
    plt = _pyplot()
    titles = list(summaries)
    first = summaries[titles[0]]
    names = predicate_names(first)
    rnd = random_baseline(first)
    x = np.arange(len(names))
    width = 0.8 / len(titles)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.32 * len(names) + 2), 3.8), dpi=120)
    for i, t in enumerate(titles):
        ys = [_shown(summaries[t][n])["f1"] for n in names]
        ys = [np.nan if y is None else y for y in ys]  # no bar where F1 is undefined
        ax.bar(x - 0.4 + width * (i + 0.5), ys, width, label=t)
    rnd_y = [rnd[n]["f1"] if first[n]["support"] else np.nan for n in names]
    ax.scatter(x, rnd_y, marker="_", s=120, c="k", label="random", zorder=3)
    ax.set_xticks(x, names, rotation=70, ha="right", fontsize=7)
    ax.set_ylim(0, 1.02)
    ax.set_ylabel("F1")
    overall = ", ".join(
        f"{t}: Overall {summaries[t]['Overall']['f1']:.2f}, Average {summaries[t]['Average']['f1']:.2f}"
        for t in titles
    )
    ax.set_title(f"{title}\n{overall}", fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(os.fspath(path))
    plt.close(fig)


def plot_curves(
    records: Sequence[Mapping[str, Any]], path: str | os.PathLike, title: str = ""
) -> None:
    """Training curves from ``metrics.jsonl`` records: loss (left), F1 (right) per epoch.

    Train-step losses (``kind == "train_step"``) are drawn thin against fractional epochs;
    per-epoch records (``kind == "epoch"``) of every split are drawn with markers.
    """
    plt = _pyplot()
    steps = [r for r in records if r.get("kind") == "train_step"]
    epochs = [r for r in records if r.get("kind") == "epoch"]
    fig, (ax_l, ax_f) = plt.subplots(1, 2, figsize=(9, 3.6), dpi=120)
    if steps and epochs:
        # fractional epoch of each step, from the steps per epoch seen in the epoch records
        last_step = {r["epoch"]: r["step"] for r in epochs if r.get("split") == "train"}
        per_epoch = max(last_step.values()) / max(last_step) if last_step else 1.0
        ax_l.plot(
            [r["step"] / per_epoch for r in steps],
            [r["loss"] for r in steps],
            lw=0.8,
            alpha=0.5,
            label="train (steps)",
        )
    splits = list(dict.fromkeys(r["split"] for r in epochs))
    for split in splits:
        rs = [r for r in epochs if r["split"] == split]
        xs = [r["epoch"] for r in rs]
        ax_l.plot(xs, [r["loss"] for r in rs], marker="o", label=split)
        ax_f.plot(xs, [r["overall_f1"] for r in rs], marker="o", label=f"{split} Overall")
        ax_f.plot(xs, [r["average_f1"] for r in rs], marker="s", ls="--", label=f"{split} Average")
    ax_l.set_xlabel("epoch")
    ax_l.set_ylabel("loss (per example)")
    ax_f.set_xlabel("epoch")
    ax_f.set_ylabel("F1")
    ax_f.set_ylim(0, 1.02)
    for ax in (ax_l, ax_f):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(os.fspath(path))
    plt.close(fig)
