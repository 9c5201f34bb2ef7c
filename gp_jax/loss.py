"""DNF cross entropy and class-balanced weights (docs/design.md section 4).

Axis names: B batch, N propositions, P predicates. Label matrices are
``bool [B, 2, 2, N]``: (pre | post, pos | neg, proposition). A proposition that is
in neither the pos nor the neg row of an image is unknown and contributes nothing.

Weights are ``[2, P]``: row 0 weighs positive labels, row 1 negative labels, per
predicate; ``prop_predicate [N]`` (``Layout.prop_predicate``) maps each
proposition to its predicate.

The loss functions are pure JAX and jit-friendly; the weight helpers run on the host
with NumPy (they are computed once from the training split's label counts).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "beta_from_counts",
    "class_balanced_weights",
    "dnf_cross_entropy",
    "label_counts",
]


def dnf_cross_entropy(
    logits_props: jax.Array,
    labels: jax.Array,
    weights: jax.Array | np.ndarray | None,
    prop_predicate: jax.Array | np.ndarray,
    mask: jax.Array | None = None,
    entry_mask: jax.Array | None = None,
    reduction: str = "mean",
) -> jax.Array:
    """DNF cross entropy: ``pos * softplus(-y) + neg * softplus(y)``.

    Summed over the labelled entries of the pre and post image of each example,
    weighted per (sign, predicate), then averaged (``reduction="mean"``) or summed
    (``"sum"``, the original code's) over the real examples of the batch.

    Args:
      logits_props: ``[B, 2, N]`` float, proposition logits y of the pre and post image.
      labels: ``[B, 2, 2, N]`` bool, (pre | post, pos | neg, N).
      weights: ``[2, P]`` float (pos row, neg row) or None for unweighted.
      prop_predicate: ``[N]`` int, predicate index of each proposition.
      mask: ``[B]`` float, 1 for real examples and 0 for padding; None means all real.
      entry_mask: ``[B, 2, N]`` bool/float, entries to count (e.g. propositions whose
        combination is valid in that image); None means all.
      reduction: "mean" or "sum" over the real examples.

    Returns:
      Scalar float32: summed weighted loss / number of real examples (0 if none), or the
      sum itself.
    """
    if reduction not in ("mean", "sum"):
        raise ValueError(f"dnf_cross_entropy: reduction must be 'mean' or 'sum', got {reduction!r}")
    y = logits_props.astype(jnp.float32)
    pos = labels[..., 0, :].astype(jnp.float32)
    neg = labels[..., 1, :].astype(jnp.float32)
    if weights is not None:
        w = jnp.asarray(weights, jnp.float32)[:, jnp.asarray(prop_predicate)]  # [2, N]
        pos = pos * w[0]
        neg = neg * w[1]
    # softplus(-y) = -log sigmoid(y), softplus(y) = -log(1 - sigmoid(y)); jax's softplus
    # is the stable logaddexp(y, 0) form, finite for any finite y.
    per_entry = pos * jax.nn.softplus(-y) + neg * jax.nn.softplus(y)  # [B, 2, N]
    if entry_mask is not None:
        per_entry = per_entry * entry_mask.astype(jnp.float32)
    per_example = per_entry.sum(axis=(-2, -1))  # [B]
    if mask is None:
        return per_example.sum() if reduction == "sum" else per_example.mean()
    mask = mask.astype(jnp.float32)
    total = (per_example * mask).sum()
    return total if reduction == "sum" else total / jnp.maximum(mask.sum(), 1.0)


def label_counts(labels: np.ndarray, prop_predicate: np.ndarray, num_predicates: int) -> np.ndarray:
    """Counts labelled entries per (sign, predicate) over a split, pre and post together.

    Args:
      labels: ``[..., 2, 2, N]`` bool, e.g. ``[E, 2, 2, N]`` for E examples.
      prop_predicate: ``[N]`` int.
      num_predicates: P.

    Returns:
      ``[2, P]`` int64: row 0 positive labels, row 1 negative labels.
    """
    labels = np.asarray(labels, bool)
    prop_predicate = np.asarray(prop_predicate)
    if labels.ndim < 3 or labels.shape[-3:-1] != (2, 2):
        raise ValueError(f"labels must have shape [..., 2, 2, N], got {labels.shape}")
    if labels.shape[-1] != prop_predicate.shape[0]:
        raise ValueError(
            f"labels have N={labels.shape[-1]} propositions but prop_predicate has "
            f"{prop_predicate.shape[0]}"
        )
    per_prop = labels.reshape(-1, 2, 2, labels.shape[-1]).sum(axis=(0, 1))  # [2, N]
    counts = np.zeros((2, num_predicates), np.int64)
    np.add.at(counts, (slice(None), prop_predicate), per_prop)
    return counts


def beta_from_counts(counts: np.ndarray) -> float:
    """Beta of the original code: ``(G - 1) / G`` with G the geometric mean of the nonzero counts.

    Args:
      counts: ``[2, P]`` (or any shape) label counts; zeros are ignored.

    Returns:
      beta in [0, 1); 0 (= unweighted) when there are no counts or G <= 1.
    """
    counts = np.asarray(counts, np.float64)
    nonzero = counts[counts > 0]
    if nonzero.size == 0:
        return 0.0
    g = float(np.exp(np.log(nonzero).mean()))
    if g <= 1.0:
        return 0.0
    return (g - 1.0) / g


def class_balanced_weights(counts: np.ndarray, beta: float) -> np.ndarray:
    """Class-balanced weights of Cui et al. 2019: ``w = (1 - beta) / (1 - beta^n)``.

    Rescaled so that the weights average to 1 over the entries with n > 0; entries with
    n = 0 get weight 0. ``beta = 0`` gives 1 everywhere it occurs; ``beta = 1`` is the
    limit ``w ~ 1 / n``.

    Args:
      counts: ``[2, P]`` nonnegative label counts (pos row, neg row) of the training split.
      beta: in [0, 1].

    Returns:
      ``[2, P]`` float32 weights.
    """
    counts = np.asarray(counts, np.float64)
    if np.any(counts < 0) or not np.all(np.isfinite(counts)):
        raise ValueError("class_balanced_weights: counts must be finite and nonnegative")
    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"class_balanced_weights: beta must be in [0, 1], got {beta}")
    occurs = counts > 0
    n = np.where(occurs, counts, 1.0)
    if beta >= 1.0:
        w = 1.0 / n
    elif beta == 0.0:
        w = np.ones_like(n)
    else:
        # -expm1(n log beta) is 1 - beta^n without cancellation when beta is close to 1.
        w = (1.0 - beta) / -np.expm1(n * np.log(beta))
    w = np.where(occurs, w, 0.0)
    if occurs.any():
        w = w / w[occurs].mean()
    return w.astype(np.float32)
