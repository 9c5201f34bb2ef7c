"""DNF cross entropy and class-balanced weights (docs/design.md section 4).

Axis names: B batch, N propositions, P predicates. Label matrices are
``bool [B, 2, 2, N]``: (pre | post, pos | neg, proposition). A proposition that is
in neither the pos nor the neg row of an image is unknown and contributes nothing.

Weights are ``[2, P]``: row 0 weighs positive labels, row 1 negative labels, per
predicate; ``prop_predicate [N]`` (``Layout.prop_predicate``) maps each
proposition to its predicate.

The loss functions are pure JAX and jit-friendly; the weight helpers run on the host
with NumPy (they are computed once from the training split's label counts).

The constraint loss (:func:`constraint_loss`) uses the domain's ground axiom clauses
(:class:`Clauses`, from :func:`gp_jax.pddl.consistent.axiom_clauses`, built once on the
host as padded ``[K, L]`` index arrays: K clauses of at most L literals): for each image, the
expected number of clauses broken under independent Bernoullis ``sigmoid(y)`` per
proposition. It needs no label: it teaches the propositions that no action labels what the
axioms say of them.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

if TYPE_CHECKING:
    from gp_jax.pddl import Pddl

__all__ = [
    "Clauses",
    "beta_from_counts",
    "class_balanced_weights",
    "constraint_loss",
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


@dataclasses.dataclass(frozen=True)
class Clauses:
    """Ground clauses over N propositions, hashable (a compile-time constant of the steps).

    Attributes:
      literals: one tuple per clause of signed 1-based literals (DIMACS): ``n + 1`` says
        proposition n is true, ``-(n + 1)`` that it is false.
      num_propositions: N.
    """

    literals: tuple[tuple[int, ...], ...]
    num_propositions: int

    def __post_init__(self) -> None:
        for k, clause in enumerate(self.literals):
            if not clause or any(not 0 < abs(d) <= self.num_propositions for d in clause):
                raise ValueError(
                    f"Clauses: clause {k} {clause} is empty or names a proposition outside "
                    f"1..{self.num_propositions}"
                )

    @classmethod
    def from_pddl(cls, pddl: Pddl, propositions: Sequence[str]) -> Clauses:
        """The ground axiom clauses of a ``gp_jax.pddl.Pddl``, the MaxSAT decoder's
        (:func:`gp_jax.pddl.consistent.axiom_clauses`), over ``propositions`` (the layout's
        order; each of the domain's propositions must be one of them)."""
        from gp_jax.pddl import consistent

        where = {name: i for i, name in enumerate(propositions)}
        missing = [name for name in pddl.propositions if name not in where]
        if missing:
            raise ValueError(
                f"Clauses.from_pddl: the layout lacks the domain's propositions {missing[:5]}"
            )
        index = [where[name] for name in pddl.propositions]
        return cls(
            tuple(
                tuple((index[abs(d) - 1] + 1) * (1 if d > 0 else -1) for d in clause)
                for clause in consistent.axiom_clauses(pddl)
            ),
            len(propositions),
        )

    def __len__(self) -> int:
        return len(self.literals)

    @functools.cached_property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(index int32 [K, L], negated bool [K, L], mask bool [K, L])``: each clause's
        propositions, whether each literal is negated, and which entries are literals (the
        rest pad a clause shorter than L)."""
        k = len(self.literals)
        width = max((len(c) for c in self.literals), default=1)
        index = np.zeros((k, width), np.int32)
        negated = np.zeros((k, width), bool)
        mask = np.zeros((k, width), bool)
        for i, clause in enumerate(self.literals):
            index[i, : len(clause)] = [abs(d) - 1 for d in clause]
            negated[i, : len(clause)] = [d < 0 for d in clause]
            mask[i, : len(clause)] = True
        return index, negated, mask


def constraint_loss(
    logits_props: jax.Array,
    clauses: Clauses,
    mask: jax.Array | None = None,
    entry_mask: jax.Array | None = None,
    reduction: str = "mean",
) -> jax.Array:
    """The expected number of broken ground clauses per example, under independent Bernoullis.

    A clause of literals l1..lk is broken when every literal is false: with ``p_n =
    sigmoid(y_n)``, ``P(broken) = prod_i P(l_i false)``, computed in log space as
    ``exp(-sum_i softplus(s_i * y_i))`` (``s = +1`` for a positive literal, whose ``P(false) =
    sigmoid(-y)``; ``-1`` for a negated one). Summed over the clauses of the pre and the post
    image of each example, then averaged (``"mean"``) or summed (``"sum"``) over the real
    examples, as :func:`dnf_cross_entropy` does. Bounded in ``[0, K]`` per image, with a
    gradient bounded by 1 per literal; zero (to float precision) on confident predictions
    that obey every clause.

    A clause with a literal outside ``entry_mask`` (a proposition the network does not score
    in that image, e.g. an argument without a box) does not count: that proposition is free,
    as it is for the decoder.

    Args:
      logits_props: ``[B, 2, N]`` float, proposition logits of the pre and post image.
      clauses: the K ground clauses (:class:`Clauses`; their arrays become constants).
      mask: ``[B]`` float, 1 for real examples and 0 for padding; None means all real.
      entry_mask: ``[B, 2, N]`` bool/float, the scored entries; None means all.
      reduction: "mean" or "sum" over the real examples.

    Returns:
      Scalar float32.
    """
    if reduction not in ("mean", "sum"):
        raise ValueError(f"constraint_loss: reduction must be 'mean' or 'sum', got {reduction!r}")
    y = logits_props.astype(jnp.float32)
    if clauses.num_propositions != y.shape[-1]:
        raise ValueError(
            f"constraint_loss: clauses over {clauses.num_propositions} propositions, logits "
            f"have {y.shape[-1]}"
        )
    if not len(clauses):
        return jnp.zeros((), jnp.float32)
    index, negated, lit_mask = clauses.arrays
    sign = np.where(negated, -1.0, 1.0).astype(np.float32)  # [K, L]
    lit = y[..., index]  # [B, 2, K, L]
    log_false = -jax.nn.softplus(sign * lit) * lit_mask  # log P(literal false); 0 on padding
    broken = jnp.exp(log_false.sum(axis=-1))  # [B, 2, K]
    if entry_mask is not None:
        scored = entry_mask.astype(bool)[..., index] | ~lit_mask  # [B, 2, K, L]
        broken = broken * scored.all(axis=-1)
    per_example = broken.sum(axis=(-2, -1))  # [B]
    if mask is None:
        return per_example.sum() if reduction == "sum" else per_example.mean()
    mask = mask.astype(jnp.float32)
    total = (per_example * mask).sum()
    return total if reduction == "sum" else total / jnp.maximum(mask.sum(), 1.0)
