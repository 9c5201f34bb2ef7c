"""Temperature scaling per predicate, the expected calibration error and reliability diagrams.

The classifier's probabilities are ``sigmoid(logit)``. After training, one temperature per
predicate ``T [P]`` is fitted on the validation split, minimising the negative log-likelihood
of the labelled entries (every image, every proposition whose label is known):
``sigmoid(logit / T[prop_predicate[n]])``. A temperature changes no thresholded prediction
(the sign of a logit stays), only how sure the probabilities are; the consistent-state
decoder (`gp_jax.pddl.consistent`) weighs propositions by them.

The fit is exact and needs no optimiser library: with ``b = 1 / T`` the NLL
``sum softplus(-s * b * z)`` (``s = +-1``) is convex in ``b``, so its minimum is the root of
the increasing gradient ``sum (sigmoid(b z) - t) z``, found by bisection on ``log b``.

Platt scaling (:func:`fit_platt`) fits a bias per predicate beside the temperature,
``sigmoid(logit / T + b)``: a class-balanced loss weighs the positives and negatives of a
predicate differently, which shifts its logits by about the log of the weights' ratio, and
no temperature undoes a shift. The NLL is convex in ``(1 / T, b)``; Newton's method on the
2 x 2 system of each group reaches its minimum.

The expected calibration error (ECE) pools the labelled entries into 15 equal-width bins of
the predicted probability: ``sum_b n_b / n * |mean(p in b) - mean(t in b)|``.

Plain NumPy (the plot: matplotlib), no JAX.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "NUM_BINS",
    "apply_temperatures",
    "biases_from_metadata",
    "ece",
    "ece_table",
    "fit_platt",
    "fit_temperatures",
    "labelled_entries",
    "plot_reliability",
    "reliability",
    "temperatures_from_metadata",
]

NUM_BINS = 15
METADATA_KEY = "temperatures"  # checkpoint metadata: {predicate: T}
BIAS_KEY = "biases"  # checkpoint metadata: {predicate: b}, beside the temperatures (Platt)
# bisection range of 1 / T: temperatures from 1e-3 to 1e3
_LOG_B_RANGE = (np.log(1e-3), np.log(1e3))


def sigmoid(x: np.ndarray) -> np.ndarray:
    """The logistic function in float64, of ``x``'s shape (through tanh: no overflow for
    large |x|)."""
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(x, np.float64)))


def labelled_entries(
    logits: np.ndarray, labels: np.ndarray, valid: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The labelled (logit, target) entries of a split, with their proposition index.

    Args:
      logits: ``float [E, 2, N]`` (pre | post images) or ``[E, N]``.
      labels: ``bool [E, 2, 2, N]`` (pre | post, pos | neg, N) or ``[E, 2, N]`` (pos | neg).
      valid: ``bool`` of ``logits``' shape, the entries the network scored (default all).

    Returns:
      ``(z float [M], t bool [M], n int [M])``: logit, truth and proposition of every
      labelled valid entry.
    """
    logits = np.asarray(logits, np.float64)
    labels = np.asarray(labels, bool)
    if labels.shape[:-1] != (*logits.shape[:-1], 2) or labels.shape[-1] != logits.shape[-1]:
        raise ValueError(
            f"labels: expected {(*logits.shape[:-1], 2, logits.shape[-1])} (pos | neg) for "
            f"logits {logits.shape}, got {labels.shape}"
        )
    pos, neg = labels[..., 0, :], labels[..., 1, :]
    keep = pos | neg
    if valid is not None:
        keep &= np.asarray(valid, bool)
    prop = np.broadcast_to(np.arange(logits.shape[-1]), logits.shape)
    return logits[keep], pos[keep], prop[keep]


def fit_temperatures(
    logits: np.ndarray,
    targets: np.ndarray,
    groups: np.ndarray,
    num_groups: int,
    iterations: int = 80,
) -> np.ndarray:
    """The NLL-minimising temperature of each group (predicate).

    Args:
      logits: ``float [M]`` labelled entries' logits.
      targets: ``bool [M]`` their truth.
      groups: ``int [M]`` each entry's group (its proposition's predicate), in ``[0, G)``.
      num_groups: G.
      iterations: bisection steps on ``log(1 / T)`` (80 reach float64 precision).

    Returns:
      ``float [G]`` temperatures; 1 for a group without entries, or whose entries are all
      of one class and correctly signed (the NLL then falls without bound as T -> 0: the
      range's bound 1e-3 would be no estimate); within ``[1e-3, 1e3]`` otherwise.
    """
    z, t, g = _entries(logits, targets, groups)

    def gradient(log_b: np.ndarray) -> np.ndarray:  # d NLL / d b per group, increasing in b
        b = np.exp(log_b)[g]
        return np.bincount(g, (sigmoid(b * z) - t) * z, minlength=num_groups)

    lo = np.full(num_groups, _LOG_B_RANGE[0])
    hi = np.full(num_groups, _LOG_B_RANGE[1])
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        up = gradient(mid) < 0  # the minimum lies at a larger b
        lo = np.where(up, mid, lo)
        hi = np.where(up, hi, mid)
    temps = np.exp(-0.5 * (lo + hi))
    count, _, wrong = _group_counts(z, t, g, num_groups)
    # separable groups (every logit correctly signed) have no finite optimum
    temps[(count == 0) | (wrong == 0)] = 1.0
    return temps


def _entries(
    logits: np.ndarray, targets: np.ndarray, groups: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Labelled entries as ``(z float64 [M], t float64 [M] in {0, 1}, g int64 [M])``."""
    z = np.asarray(logits, np.float64)
    t = np.asarray(targets, bool).astype(np.float64)
    g = np.asarray(groups, np.int64)
    if not (z.shape == t.shape == g.shape and z.ndim == 1):
        raise ValueError(
            f"logits, targets, groups: expected equal [M], got {z.shape, t.shape, g.shape}"
        )
    return z, t, g


def _group_counts(
    z: np.ndarray, t: np.ndarray, g: np.ndarray, num_groups: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``int [G]`` each group's entries, positives, and wrongly signed (or zero) logits."""
    count = np.bincount(g, minlength=num_groups)
    positives = np.bincount(g, t, minlength=num_groups)
    wrong = np.bincount(g, ((z > 0) != (t > 0.5)) | (z == 0), minlength=num_groups)
    return count, positives, wrong


def fit_platt(
    logits: np.ndarray,
    targets: np.ndarray,
    groups: np.ndarray,
    num_groups: int,
    iterations: int = 50,
) -> tuple[np.ndarray, np.ndarray]:
    """The NLL-minimising temperature and bias of each group: ``sigmoid(z / T + b)``.

    Args:
      logits, targets, groups, num_groups: as :func:`fit_temperatures`.
      iterations: Newton steps (each halved until the NLL does not rise).

    Returns:
      ``(T float [G], b float [G])``; ``(1, 0)`` for a group without entries, with entries of
      one class only, or whose entries are all correctly signed (no finite optimum); ``T``
      within ``[1e-3, 1e3]``.
    """
    z, t, g = _entries(logits, targets, groups)
    lo, hi = np.exp(_LOG_B_RANGE[0]), np.exp(_LOG_B_RANGE[1])

    def nll(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # per group
        x = a[g] * z + b[g]
        return np.bincount(g, np.logaddexp(0.0, x) - t * x, minlength=num_groups)

    a, b = np.ones(num_groups), np.zeros(num_groups)
    current = nll(a, b)
    for _ in range(iterations):
        p = sigmoid(a[g] * z + b[g])
        r, w = p - t, p * (1.0 - p)
        ga, gb = (np.bincount(g, v, minlength=num_groups) for v in (r * z, r))
        haa, hab, hbb = (np.bincount(g, v, minlength=num_groups) for v in (w * z * z, w * z, w))
        det = haa * hbb - hab * hab
        ok = det > 1e-12 * np.maximum(haa * hbb, 1e-300)
        safe = np.where(ok, det, 1.0)
        da = np.where(ok, (hbb * ga - hab * gb) / safe, 0.0)
        db = np.where(ok, (haa * gb - hab * ga) / safe, 0.0)
        step = np.ones(num_groups)
        for _ in range(30):  # halve each group's step until its NLL does not rise
            na, nb = np.clip(a - step * da, lo, hi), b - step * db
            new = nll(na, nb)
            worse = new > current + 1e-12 * np.abs(current)
            if not worse.any():
                break
            step = np.where(worse, 0.5 * step, step)
        a, b = np.where(worse, a, na), np.where(worse, b, nb)
        current = np.where(worse, current, new)
    count, positives, wrong = _group_counts(z, t, g, num_groups)
    keep = (count == 0) | (positives == 0) | (positives == count) | (wrong == 0)
    a[keep], b[keep] = 1.0, 0.0
    return 1.0 / a, b


def apply_temperatures(
    logits: np.ndarray,
    temperatures: np.ndarray,
    prop_predicate: np.ndarray,
    biases: np.ndarray | None = None,
) -> np.ndarray:
    """``float [..., N]`` logits divided by their predicate's temperature (``[P]``), plus its
    bias (``[P]``, Platt scaling) when given."""
    pp = np.asarray(prop_predicate)
    out = np.asarray(logits) / np.asarray(temperatures)[pp]
    return out if biases is None else out + np.asarray(biases)[pp]


def reliability(
    probs: np.ndarray, targets: np.ndarray, num_bins: int = NUM_BINS
) -> dict[str, np.ndarray]:
    """Per bin of ``[0, 1]``: ``count [B]``, ``confidence [B]`` (mean p), ``frequency [B]``
    (mean truth); NaN for empty bins."""
    p = np.asarray(probs, np.float64)
    t = np.asarray(targets, bool).astype(np.float64)
    b = np.clip((p * num_bins).astype(np.int64), 0, num_bins - 1)
    count = np.bincount(b, minlength=num_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        conf = np.bincount(b, p, minlength=num_bins) / count
        freq = np.bincount(b, t, minlength=num_bins) / count
    return {"count": count, "confidence": conf, "frequency": freq}


def ece(probs: np.ndarray, targets: np.ndarray, num_bins: int = NUM_BINS) -> float | None:
    """The expected calibration error of ``float [M]`` probabilities of ``bool [M]`` truths
    (None without entries)."""
    r = reliability(probs, targets, num_bins)
    n = r["count"].sum()
    if not n:
        return None
    full = r["count"] > 0
    gap = np.abs(r["confidence"][full] - r["frequency"][full])
    return float((r["count"][full] * gap).sum() / n)


def ece_table(
    logits: np.ndarray,
    targets: np.ndarray,
    props: np.ndarray,
    prop_predicate: np.ndarray,
    predicates: Sequence[str],
    temperatures: np.ndarray | None = None,
    biases: np.ndarray | None = None,
) -> dict[str, Any]:
    """``{"overall": ECE, "per_predicate": {predicate: ECE | None}, "count": {...}}`` of
    labelled entries (``z [M]``, ``t [M]``, proposition ``n [M]``), after ``temperatures
    [P]`` (and ``biases [P]``, Platt scaling) when given."""
    groups = np.asarray(prop_predicate)[np.asarray(props, np.int64)]
    z = np.asarray(logits, np.float64)
    if temperatures is not None:
        z = z / np.asarray(temperatures, np.float64)[groups]
    if biases is not None:
        z = z + np.asarray(biases, np.float64)[groups]
    p = sigmoid(z)
    t = np.asarray(targets, bool)
    return {
        "overall": ece(p, t),
        "per_predicate": {
            name: ece(p[groups == i], t[groups == i]) for i, name in enumerate(predicates)
        },
        "count": {name: int((groups == i).sum()) for i, name in enumerate(predicates)},
    }


def temperatures_from_metadata(
    metadata: Mapping[str, Any], predicates: Sequence[str], where: str = "metadata"
) -> np.ndarray | None:
    """``float [P]`` temperatures of a checkpoint's metadata (``"temperatures": {predicate:
    T}``), None when it holds none (an uncalibrated checkpoint).

    Raises:
      ValueError: an entry names an unknown predicate, misses one, or is not a positive number.
    """
    out = _per_predicate(metadata, METADATA_KEY, predicates, where)
    if out is not None and not np.all(out > 0):
        raise ValueError(f"{where}: '{METADATA_KEY}' must be positive numbers, got {out.tolist()}")
    return out


def biases_from_metadata(
    metadata: Mapping[str, Any], predicates: Sequence[str], where: str = "metadata"
) -> np.ndarray | None:
    """``float [P]`` biases of a checkpoint's metadata (``"biases": {predicate: b}``, fitted
    beside its temperatures by :func:`fit_platt`), None when it holds none.

    Raises:
      ValueError: an entry names an unknown predicate, misses one, or is not a finite number;
        or biases without temperatures.
    """
    out = _per_predicate(metadata, BIAS_KEY, predicates, where)
    if out is not None and metadata.get(METADATA_KEY) is None:
        raise ValueError(f"{where}: '{BIAS_KEY}' without '{METADATA_KEY}'")
    return out


def _per_predicate(
    metadata: Mapping[str, Any], key: str, predicates: Sequence[str], where: str
) -> np.ndarray | None:
    """``float [P]``: ``metadata[key]``, a map of every predicate to a finite number, in
    predicate order; None where the key is absent."""
    saved = metadata.get(key)
    if saved is None:
        return None
    if not isinstance(saved, Mapping) or set(saved) != set(predicates):
        raise ValueError(
            f"{where}: '{key}' must map every predicate {list(predicates)} to a number, got "
            f"{saved!r}"
        )
    values = [saved[p] for p in predicates]
    numbers = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
    if not (numbers and np.all(np.isfinite(values))):
        raise ValueError(f"{where}: '{key}' must be finite numbers, got {saved!r}")
    return np.asarray(values, np.float64)


def plot_reliability(
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
    path: str | os.PathLike[str],
    title: str,
    num_bins: int = NUM_BINS,
) -> None:
    """A reliability diagram: per curve ``name -> (probs [M], targets [M])``, the truth's
    frequency against the mean confidence of each bin, with the diagonal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot([0, 1], [0, 1], color="0.6", linestyle="--", label="calibrated")
    for name, (p, t) in curves.items():
        r = reliability(p, t, num_bins)
        full = r["count"] > 0
        e = ece(p, t, num_bins)
        label = name if e is None else f"{name} (ECE {e:.3f})"
        ax.plot(r["confidence"][full], r["frequency"][full], marker="o", label=label)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("predicted probability")
    ax.set_ylabel("fraction true")
    ax.set_title(title)
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
