"""Side-by-side Table I of two (or more) finished 20BN runs, e.g. DNF CE and DNF WCE.

```
python -m experiments.compare_20bn runs/20bn_ce runs/20bn_wce [--out runs/20bn_compare]
```

Reads each work dir's ``results.json`` (written by ``python -m experiments.20bn_ce`` /
``20bn_wce`` after the test evaluation) and writes ``comparison.md`` (Dist, then P, R, F1
of each run per predicate, Average, Overall, the random baseline and the paper's F1) and
``per_predicate_f1.png`` into ``--out`` (default: the parent of the first work dir).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gp_jax import report as report_lib


def load_results(workdir: str | Path) -> dict[str, Any]:
    """A run's ``results.json``; ValueError naming the folder and the command to run first."""
    path = Path(workdir) / "results.json"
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
    lines = [
        "# 20BN: " + " vs ".join(titles) + " (test split)",
        "",
        *(
            f"- {t}: `{w}`, model `{r['config']['model_name']}`, {r['step']} steps, "
            f"Overall F1 {r['test']['overall_f1']:.3f}, Average F1 {r['test']['average_f1']:.3f}"
            for t, w, r in zip(titles, workdirs, runs, strict=True)
        ),
        "",
    ]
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m experiments.compare_20bn",
        description="Side-by-side Table I of finished 20BN runs (e.g. CE and WCE).",
    )
    parser.add_argument("workdirs", nargs="+", help="work dirs of finished runs (CE first)")
    parser.add_argument("--out", default=None, help="default: parent of the first work dir")
    args = parser.parse_args(argv)
    out = args.out or str(Path(args.workdirs[0]).resolve().parent)
    try:
        text = compare(args.workdirs, out)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(text)
    print(f"written: {out}/comparison.md, {out}/per_predicate_f1.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
