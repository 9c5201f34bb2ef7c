"""Side-by-side Table I of two (or more) finished 20BN runs, e.g. DNF CE and DNF WCE.

```
python -m experiments.compare_20bn runs/20bn_ce runs/20bn_wce [--out runs/20bn_compare]
```

Reads each work dir's ``results.json`` (written by ``python -m experiments.20bn_ce`` /
``20bn_wce`` after the test evaluation) and writes ``comparison.md`` (the runs' setups side
by side: preset, label rule, domain hash, evaluation frames, absent objects, backbone
BatchNorm, training frames, loss reduction, backbone weights, flagged where they differ;
then Dist, Pos. frac., P, R, F1 of each run per predicate, Average, Overall, the random
baseline and the paper's F1) and ``per_predicate_f1.png`` into ``--out`` (default: the
parent of the first work dir); see
`gp_jax.envs.twentybn.report.compare`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from gp_jax.envs.twentybn import report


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
        text = report.compare(args.workdirs, out)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(text)
    print(f"written: {out}/comparison.md, {out}/per_predicate_f1.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
