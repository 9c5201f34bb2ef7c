"""Per-predicate classification metrics, accumulated jit-friendly (docs/design.md section 4).

A prediction is "true" when the proposition's logit is > 0 (sigmoid > 0.5).
Counting works in two steps:

1. On device, inside the jitted step: :func:`counts_from_labels` (partial labels, only
   the labelled entries count) or :func:`counts_from_state` (full ground-truth state,
   every entry counts) returns a :data:`Counts` pytree ``{"tp", "fp", "fn", "tn"}`` of
   ``[P]`` int32 arrays. Counts of successive batches are added with :func:`add_counts`
   (or ``jax.tree.map(operator.add, ...)``).
2. On the host: :func:`summarize` turns the summed counts into precision, recall, F1,
   support, accuracy and label distribution per predicate, plus *Overall* (micro: all
   entries pooled) and *Average* (macro: mean over the predicates that have support).

Conventions (stated because they decide the 0/0 cases):

* ``support`` = number of positive ground-truth entries (tp + fn), as in sklearn;
  ``count`` = number of counted entries (tp + fp + fn + tn);
  ``dist`` = support / count, the fraction of positive labels (Table I's "Pos. frac.";
  the paper's "Dist", each predicate's share of all labelled entries, is
  ``gp_jax.report.label_share``).
* precision = tp / (tp + fp), recall = tp / (tp + fn), F1 = 2 tp / (2 tp + fp + fn);
  each is 0 when its denominator is 0; accuracy and dist are 0 when count is 0.
* *Average* is the mean over the predicates with support > 0 (for the others recall,
  hence F1, is undefined); its ``support``/``count`` are the totals.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "Counts",
    "add_counts",
    "counts_from_labels",
    "counts_from_state",
    "format_table",
    "proposition_counts_from_state",
    "summarize",
    "zeros_counts",
]

Counts = dict[str, jax.Array]
_KEYS = ("tp", "fp", "fn", "tn")


def zeros_counts(num_predicates: int) -> Counts:
    """An all-zero :data:`Counts` pytree of ``[P]`` int32 arrays."""
    return {k: jnp.zeros((num_predicates,), jnp.int32) for k in _KEYS}


def add_counts(a: Counts, b: Counts) -> Counts:
    """Elementwise sum of two :data:`Counts` (works on jax or numpy arrays)."""
    return jax.tree.map(operator.add, a, b)


def _confusion(
    predicted: jax.Array,
    target: jax.Array,
    counted: jax.Array,
    prop_predicate: jax.Array | np.ndarray,
    num_predicates: int,
) -> Counts:
    """Segment-sums the confusion of ``[..., N]`` bool arrays per predicate -> ``[P]`` int32."""
    n = predicted.shape[-1]
    predicted = predicted.reshape(-1, n)
    target = target.reshape(-1, n)
    counted = counted.reshape(-1, n)
    cells = {
        "tp": predicted & target,
        "fp": predicted & ~target,
        "fn": ~predicted & target,
        "tn": ~predicted & ~target,
    }
    seg = jnp.asarray(prop_predicate, jnp.int32)
    out = {}
    for k, cell in cells.items():
        per_prop = (cell & counted).sum(axis=0, dtype=jnp.int32)  # [N]
        out[k] = jax.ops.segment_sum(per_prop, seg, num_segments=num_predicates)
    return out


def _broadcast_masks(
    shape: tuple[int, ...], mask: jax.Array | None, entry_mask: jax.Array | None
) -> jax.Array:
    """bool ``[B, 2, N]``: entries of real examples (``mask [B]``) that ``entry_mask`` keeps."""
    keep = jnp.ones(shape, bool)
    if mask is not None:
        keep = keep & (mask.astype(jnp.float32) > 0).reshape(mask.shape + (1,) * (len(shape) - 1))
    if entry_mask is not None:
        keep = keep & entry_mask.astype(bool)
    return keep


def counts_from_labels(
    logits_props: jax.Array,
    labels: jax.Array,
    prop_predicate: jax.Array | np.ndarray,
    num_predicates: int,
    mask: jax.Array | None = None,
    entry_mask: jax.Array | None = None,
) -> Counts:
    """Confusion counts over the labelled entries of partial labels.

    Args:
      logits_props: ``[B, 2, N]`` proposition logits (pre, post).
      labels: ``[B, 2, 2, N]`` bool (pre | post, pos | neg, N); unlabelled entries skipped.
      prop_predicate: ``[N]`` int predicate index of each proposition.
      num_predicates: P.
      mask: ``[B]`` 1 for real examples, 0 for padding; None = all real.
      entry_mask: ``[B, 2, N]`` bool, further entries to skip when False.

    Returns:
      :data:`Counts` with ``[P]`` int32 arrays.
    """
    pos = labels[..., 0, :].astype(bool)
    neg = labels[..., 1, :].astype(bool)
    counted = (pos | neg) & _broadcast_masks(pos.shape, mask, entry_mask)
    return _confusion(logits_props > 0, pos, counted, prop_predicate, num_predicates)


def counts_from_state(
    logits_props: jax.Array,
    state: jax.Array,
    prop_predicate: jax.Array | np.ndarray,
    num_predicates: int,
    mask: jax.Array | None = None,
    entry_mask: jax.Array | None = None,
) -> Counts:
    """Confusion counts over every entry of a full ground-truth state.

    Args:
      logits_props: ``[B, 2, N]`` proposition logits (pre, post).
      state: ``[B, 2, N]`` bool, the true state of the pre and post image.
      prop_predicate, num_predicates, mask, entry_mask: as in :func:`counts_from_labels`.
    """
    state = state.astype(bool)
    counted = _broadcast_masks(state.shape, mask, entry_mask)
    return _confusion(logits_props > 0, state, counted, prop_predicate, num_predicates)


def proposition_counts_from_state(
    logits_props: jax.Array,
    state: jax.Array,
    mask: jax.Array | None = None,
    entry_mask: jax.Array | None = None,
) -> Counts:
    """:func:`counts_from_state` per proposition: ``{"tp", "fp", "fn", "tn"}`` of ``[N]``
    int32, pre and post images pooled (Gridworld's per-proposition errors and subsets)."""
    state = state.astype(bool)
    n = state.shape[-1]
    counted = _broadcast_masks(state.shape, mask, entry_mask)
    return _confusion(logits_props > 0, state, counted, np.arange(n), n)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    num = np.asarray(num, np.float64)
    den = np.asarray(den, np.float64)
    return np.divide(num, den, out=np.zeros_like(num), where=den > 0)


def _scores(tp, fp, fn, tn) -> dict[str, np.ndarray]:
    count = tp + fp + fn + tn
    support = tp + fn
    return {
        "precision": _ratio(tp, tp + fp),
        "recall": _ratio(tp, tp + fn),
        "f1": _ratio(2 * tp, 2 * tp + fp + fn),
        "accuracy": _ratio(tp + tn, count),
        "dist": _ratio(support, count),
        "support": np.asarray(support, np.int64),
        "count": np.asarray(count, np.int64),
    }


def summarize(counts: Counts, predicate_names: Sequence[str]) -> dict[str, dict[str, float]]:
    """Scores from summed counts (host side).

    Args:
      counts: :data:`Counts` of ``[P]`` arrays (jax or numpy), summed over a split.
      predicate_names: P names, in predicate index order.

    Returns:
      ``{name: {"precision", "recall", "f1", "accuracy", "dist", "support", "count"}}`` for
      every predicate, plus ``"Overall"`` (micro) and ``"Average"`` (macro over predicates
      with support > 0). Values are Python floats/ints (JSON-ready).
    """
    c = {k: np.asarray(jax.device_get(counts[k]), np.int64) for k in _KEYS}
    num_predicates = c["tp"].shape[0]
    if len(predicate_names) != num_predicates:
        raise ValueError(
            f"summarize: {len(predicate_names)} predicate names for counts over "
            f"{num_predicates} predicates"
        )
    if "Overall" in predicate_names or "Average" in predicate_names:
        raise ValueError("summarize: 'Overall' and 'Average' are reserved names")
    per = _scores(c["tp"], c["fp"], c["fn"], c["tn"])
    out: dict[str, dict[str, float]] = {}
    for i, name in enumerate(predicate_names):
        out[name] = {k: v[i].item() for k, v in per.items()}
    micro = _scores(*(c[k].sum() for k in _KEYS))
    out["Overall"] = {k: v.item() for k, v in micro.items()}
    has_support = per["support"] > 0
    macro: dict[str, float] = {}
    for k in ("precision", "recall", "f1", "accuracy", "dist"):
        macro[k] = float(per[k][has_support].mean()) if has_support.any() else 0.0
    macro["support"] = int(per["support"].sum())
    macro["count"] = int(per["count"].sum())
    out["Average"] = macro
    return out


def format_table(summary: dict[str, dict[str, float]]) -> str:
    """A Markdown table of a :func:`summarize` result (predicates, then Overall, Average)."""
    cols = ("precision", "recall", "f1", "accuracy", "dist", "support", "count")
    lines = [
        "| predicate | " + " | ".join(cols) + " |",
        "| --- |" + " ---: |" * len(cols),
    ]
    for name, row in summary.items():
        cells = [str(int(row[k])) if k in ("support", "count") else f"{row[k]:.3f}" for k in cols]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
