"""The Gridworld experiment's report: ``report.md`` (tables) and ``f1.png`` (Fig. 5)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gp_jax import report as report_lib

# the models of the experiment, in the report's order, by their titles
MODEL_TITLES = {
    "oracle": "Oracle",
    "dnf_ce": "DNF CE",
    "half_dnf": "Half DNF",
    "dnf_wce": "DNF WCE",
    "dnf_ce_unshared": "DNF CE unshared",
    "dnf_ce_constraint": "DNF CE + constraint",
}
# The paper's labels are never shared: its DNF CE figure applies to both of ours.
PAPER_TEST_F1 = {"oracle": 1.00, "dnf_ce": 0.96, "half_dnf": 0.94, "dnf_ce_unshared": 0.96}


def plot_curves(results: Mapping[str, dict], path: Path) -> None:
    """Test F1 (curve subset) per epoch per model, like the paper's Fig. 5."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=120)
    for mode, r in results.items():
        xs = [p["epoch"] for p in r["curve"]]
        ys = [p["f1"] for p in r["curve"]]
        ax.plot(xs, ys, marker="o", label=MODEL_TITLES[mode])
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("epoch")
    ax.set_ylabel("test F1 (full state, all propositions)")
    ax.set_title("Gridworld: full vs partial labels")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def format_report(summary: Mapping[str, Any]) -> str:
    """report.md: the headline table, per-predicate test F1, the data and the config."""
    results = summary["models"]
    data = summary["data"]
    cfg = summary["config"]
    lines = [
        "# Gridworld: full vs partial labels",
        "",
        f"Trained on {data['split_sizes']['train']} actions (Half DNF: "
        f"{2 * data['split_sizes']['train']} actions, one image each), tested on "
        f"{data['split_sizes']['test']} actions against the full ground-truth state "
        f"of both images. {cfg['num_epochs']} epochs, seed {cfg['seed']}, "
        f"{cfg['input']['height']} px frames. Wall time of this invocation "
        f"{summary['wall_seconds'] / 60:.1f} min (data generation included; a resumed run "
        "counts only what it redid: the *train min* columns add up every epoch's training).",
        "",
        *format_table(summary).splitlines(),
        "",
        f"*Test F1* counts all {data['num_propositions']} propositions (over distinct objects) "
        "of both images of "
        f"every test action; *changeable* counts only the {data['num_changeable']} that some "
        "action can change (where the agent, the things and the hand are, reachable, closed, "
        "locked), leaving out the static layout (`matches`, `connects`, where the door and "
        "the chest stand). DNF CE, Half DNF and DNF WCE share static literals across their "
        "training examples (all scenes show one problem, whose layout no action changes); "
        "DNF CE unshared labels each example by its own action alone, as the paper does, "
        "and so sees a key's match only where the key is tried at a lock. *Train F1* is "
        "measured during the last epoch against the labels each model trains on (full "
        "states for Oracle, partial labels for the others); *labels / image* is how many "
        "propositions those labels decide per training image.",
        "",
        "## Test F1 per predicate (all propositions)",
        "",
        "| predicate | " + " | ".join(MODEL_TITLES[m] for m in results) + " |",
        "| --- |" + " ---: |" * len(results),
    ]
    first = next(iter(results.values()))["test"]["metrics"]
    for name in first:
        cells = [f"{r['test']['metrics'][name]['f1']:.4f}" for r in results.values()]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"## Test F1 per epoch (first {cfg['curve_examples']} test actions; see f1.png)",
        "",
        "| epoch | " + " | ".join(MODEL_TITLES[m] for m in results) + " |",
        "| ---: |" + " ---: |" * len(results),
    ]
    epochs = sorted({p["epoch"] for r in results.values() for p in r["curve"]})
    for e in epochs:
        cells = []
        for r in results.values():
            point = [p for p in r["curve"] if p["epoch"] == e]
            cells.append(f"{point[0]['f1']:.4f}" if point else "-")
        lines.append(f"| {e} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Test errors per proposition (false positives / false negatives, images)",
        "",
        "| proposition | " + " | ".join(MODEL_TITLES[m] for m in results) + " |",
        "| --- |" + " ---: |" * len(results),
    ]
    names = sorted(
        {n for r in results.values() for n in r["test_errors"]},
        key=lambda n: (
            -max(
                r["test_errors"].get(n, {"fp": 0, "fn": 0})["fp"]
                + r["test_errors"].get(n, {"fp": 0, "fn": 0})["fn"]
                for r in results.values()
            )
        ),
    )
    for name in names[:15]:
        cells = []
        for r in results.values():
            e = r["test_errors"].get(name, {"fp": 0, "fn": 0})
            cells.append(f"{e['fp']} / {e['fn']}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    gen = data.get("generation_seconds")
    lines += [
        "",
        "## Data",
        "",
        f"- records: `{data['dir']}`, splits {json.dumps(data['split_sizes'])}"
        + ("" if gen is None else f", generated in {gen:.0f} s"),
        f"- sampler: {json.dumps(data['sampler'])}",
        f"- network: {data['num_combinations']} argument combinations per image",
        "",
        *report_lib.config_section(cfg),
    ]
    return "\n".join(lines)


def format_table(summary: Mapping[str, Any]) -> str:
    """The headline table: test and train F1 per model (printed by the command line)."""
    lines = [
        "| model | test F1 | test avg F1 | test accuracy | test F1 changeable | train F1 "
        "| labels / image | paper test F1 | train min | eval min |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for mode, r in summary["models"].items():
        t = r["test"]
        paper = PAPER_TEST_F1.get(mode)
        train_f1 = "-" if r["train"] is None else f"{r['train']['overall_f1']:.4f}"
        paper_f1 = "-" if paper is None else f"{paper:.2f}"
        lines.append(
            f"| {MODEL_TITLES[mode]} | {t['overall_f1']:.4f} | {t['average_f1']:.4f} | "
            f"{t['overall_accuracy']:.4f} | {r['test_changeable']['overall_f1']:.4f} | "
            f"{train_f1} | {r['labels_per_image']:.1f} | {paper_f1} | "
            f"{r['train_seconds'] / 60:.1f} | {r['eval_seconds'] / 60:.1f} |"
        )
    return "\n".join(lines)
