"""The 20BN experiment's report: Table I (``report.md``) beside the paper's, the Fig. 1-style
keyframe figures of its predictions, and the side-by-side comparison of finished runs
(``comparison.md``)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax import report as report_lib
from gp_jax.envs.twentybn.paper import PAPER_20BN

RESULTS_FILE = report_lib.RESULTS_FILE


def format_report(results: Mapping[str, Any]) -> str:
    """report.md: Table I of the test split beside the paper's, the run's facts and config."""
    return report_lib.format_run_report(results, "20BN", PAPER_20BN[results["loss"]])


Literal = tuple[str, float, bool | None]
"""(text, predicted probability that the literal holds, satisfied?); None = no prediction."""


def literals_of(
    labels: np.ndarray, probs: np.ndarray, propositions: Sequence[str]
) -> list[list[Literal]]:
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
        lits: list[Literal] = []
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
        p = PAPER_20BN.get(r.get("loss", ""))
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


def plot_keyframes(
    path: str | os.PathLike,
    images: np.ndarray,
    boxes: np.ndarray,
    present: np.ndarray,
    objects: Sequence[str],
    literals: Sequence[Sequence[Literal]],
    title: str = "",
    phase_titles: Sequence[str] = ("pre", "post"),
) -> None:
    """A Fig. 1-style figure: each keyframe with its boxes, above its literals' probabilities.

    Args:
      path: the PNG to write.
      images: ``[2, H, W, 3]`` uint8 (pre, post) keyframes.
      boxes: ``[2, O, 4]`` x1 y1 x2 y2 pixels of ``images``.
      present: ``[2, O]`` bool; absent objects get no box.
      objects: O object names.
      literals: per keyframe, the literals to list, green when satisfied, red when not, grey
        without a prediction (an argument without a box).
      title: the figure's title (e.g. the action and the video id).
    """
    import matplotlib

    matplotlib.use("Agg")  # no display needed
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    images = np.asarray(images)
    n = len(images)
    rows = max([len(lits) for lits in literals] + [1])
    h, w = images.shape[1:3]
    img_height = 3.2 * h / w
    text_height = 0.16 * rows + 0.3
    fig = plt.figure(figsize=(4.2 * n, img_height + text_height + 0.5), dpi=110)
    grid = fig.add_gridspec(2, n, height_ratios=[img_height, text_height])
    palette = plt.get_cmap("tab10")
    for i in range(n):
        ax = fig.add_subplot(grid[0, i])
        ax.imshow(images[i])
        for o, name in enumerate(objects):
            if not present[i][o]:
                continue
            x1, y1, x2, y2 = (float(v) for v in boxes[i][o])
            color = palette(o % 10)
            ax.add_patch(Rectangle((x1, y1), x2 - x1, y2 - y1, fill=False, lw=1.5, ec=color))
            ax.text(x1, y1, name, color="white", fontsize=7, va="bottom",
                    bbox={"facecolor": color, "pad": 1, "lw": 0})  # fmt: skip
        ax.set_title(phase_titles[i] if i < len(phase_titles) else f"frame {i}", fontsize=9)
        ax.axis("off")
        tax = fig.add_subplot(grid[1, i])
        tax.axis("off")
        for j, (text, prob, ok) in enumerate(literals[i]):
            color = "0.5" if ok is None else ("tab:green" if ok else "tab:red")
            value = "  -  " if ok is None or math.isnan(prob) else f"{prob:.2f}"
            tax.text(0.0, 1.0 - (j + 0.5) / rows, f"{value}  {text}", color=color,
                     fontsize=7, family="monospace", va="center", transform=tax.transAxes)  # fmt: skip
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(os.fspath(path))
    plt.close(fig)
