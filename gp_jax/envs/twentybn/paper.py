"""The paper's 20BN figures (Migimatsu & Bohg, ICRA 2022, Table I): per-predicate test F1 of
DNF CE and DNF WCE and their Overall / Average rows, shown beside a run's own (docs/paper-numbers.md).
"""

from __future__ import annotations

from typing import Any

# Per-predicate test F1 of the paper's Table I (DNF CE, DNF WCE), from the paper.
_PAPER_F1_PAIRS = {
    "is-bendable": (0.93, 0.89),
    "is-fluid": (0.13, 0.28),
    "is-holdable": (1.00, 1.00),
    "is-rigid": (0.90, 0.89),
    "is-tearable": (0.87, 0.86),
    "above": (0.68, 0.68),
    "attached": (0.35, 0.16),
    "behind": (0.58, 0.60),
    "broken": (0.35, 0.53),
    "close": (0.93, 0.91),
    "closed": (0.70, 0.71),
    "deformed": (0.09, 0.34),
    "empty": (0.52, 0.56),
    "far": (0.05, 0.16),
    "fits": (0.99, 0.97),
    "folded": (0.37, 0.48),
    "has-hole": (0.60, 0.55),
    "high": (0.43, 0.50),
    "in": (0.89, 0.89),
    "infront": (0.57, 0.58),
    "left": (0.64, 0.65),
    "low": (0.64, 0.64),
    "nextto": (0.63, 0.64),
    "on": (0.63, 0.62),
    "onsurface": (0.90, 0.90),
    "open": (0.56, 0.58),
    "right": (0.58, 0.58),
    "stacked": (0.75, 0.80),
    "stretched": (0.35, 0.37),
    "torn": (0.47, 0.57),
    "touching": (0.90, 0.89),
    "twisted": (0.19, 0.46),
    "under": (0.69, 0.69),
    "upright": (0.74, 0.71),
    "visible": (1.00, 1.00),
}

#: The paper's 20BN test results per loss ("ce", "wce"): per-predicate F1 and the
#: Overall / Average F1 rows.
PAPER_20BN: dict[str, dict[str, Any]] = {
    loss: {
        "f1": {name: pair[i] for name, pair in _PAPER_F1_PAIRS.items()},
        "Overall": 0.92,
        "Average": avg,
    }
    for i, (loss, avg) in enumerate((("ce", 0.60), ("wce", 0.65)))
}
