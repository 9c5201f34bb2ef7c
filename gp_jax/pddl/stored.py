"""A domain stored beside a model: the PDDL text and the label rule, as JSON metadata.

A checkpoint that holds ``pddl_metadata(pddl)`` rebuilds the very domain it was trained on
(``pddl_from_metadata``), so decoding a consistent state needs nothing but the checkpoint.
Plain Python; no JAX.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from gp_jax.pddl.domain import Pddl
from gp_jax.pddl.labels import FRAMES
from gp_jax.pddl.limits import PddlLimits
from gp_jax.pddl.syntax import PddlError

__all__ = ["METADATA_KEY", "pddl_from_metadata", "pddl_metadata", "stored_text"]

METADATA_KEY = "pddl"  # {"domain": text, "problem": text, "limits"?: {name: N}}


def stored_text(pddl: Pddl) -> dict[str, Any]:
    """``{"domain", "problem"}``, and ``"limits"`` where they were raised (`PddlLimits.to_json`),
    so that the domain parses again wherever it is read."""
    domain, problem = pddl.texts
    limits = pddl.limits.to_json()
    return {"domain": domain, "problem": problem, **({"limits": limits} if limits else {})}


def pddl_metadata(pddl: Pddl) -> dict[str, Any]:
    """``{"pddl": stored_text(pddl), "label_rule": {...}}`` of a parsed domain.

    Raises:
      ValueError: the domain was built from syntax trees without its text.
    """
    domain, problem = pddl.texts
    if not domain or not problem:
        raise ValueError(
            f"domain '{pddl.domain_name}': built without its PDDL text (use Pddl.from_text "
            "or Pddl.load), so it cannot be stored"
        )
    return {METADATA_KEY: stored_text(pddl), "label_rule": pddl.label_rule}


def pddl_from_metadata(
    metadata: Mapping[str, Any],
    propositions: Sequence[str] | None = None,
    where: str = "metadata",
) -> Pddl:
    """The domain a checkpoint stored (:func:`pddl_metadata`), parsed again.

    Args:
      metadata: the checkpoint's metadata.
      propositions: the model's propositions; the domain's must equal them.
      where: the metadata's place, for errors.

    Raises:
      ValueError: no stored domain (a checkpoint written before domains were stored), a
        broken one, or one whose propositions are not the model's.
    """
    stored = metadata.get(METADATA_KEY)
    if not isinstance(stored, Mapping) or not {"domain", "problem"} <= set(stored):
        raise ValueError(
            f"{where}: no stored domain ('pddl': {{'domain', 'problem'}}); this checkpoint "
            "was written before checkpoints carried their PDDL text: train it again to decode "
            "consistent states"
        )
    rule = metadata.get("label_rule") or {}
    if not isinstance(rule, Mapping):
        raise ValueError(f"{where}: 'label_rule' must be an object, got {rule!r}")
    limits = stored.get("limits") or {}
    if not isinstance(limits, Mapping):
        raise ValueError(f"{where}: 'pddl.limits' must be an object, got {limits!r}")
    try:
        pddl_limits = PddlLimits.from_json(limits)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: 'pddl.limits': {e}") from None
    try:
        pddl = Pddl.from_text(
            str(stored["domain"]),
            str(stored["problem"]),
            volatile=rule.get("volatile", ()),
            domain_file=f"{where}:pddl.domain",
            problem_file=f"{where}:pddl.problem",
            derived=rule.get("derived", ()),
            frame=rule.get("frame") or FRAMES[0],
            distinct_arguments=rule.get("arguments") != "standard",
            limits=pddl_limits,
        )
    except PddlError as e:
        raise ValueError(f"{where}: the stored domain does not parse: {e}") from None
    if propositions is not None and list(pddl.propositions) != list(propositions):
        raise ValueError(
            f"{where}: the stored domain's {pddl.num_propositions} propositions differ from the "
            f"model's {len(propositions)}"
        )
    return pddl
