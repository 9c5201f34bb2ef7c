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

RESULTS_FILE = report_lib.RESULTS_FILE


def format_report(results: Mapping[str, Any]) -> str:
    """report.md: Table I of the test split beside the paper's, the run's facts and config."""
    return report_lib.format_run_report(results, "20BN", report_lib.PAPER_20BN[results["loss"]])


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
    setups = [report_lib.setup_of(r) for r in runs]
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
