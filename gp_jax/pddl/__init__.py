"""Symbolic side of gp_jax: PDDL parsing, grounding and partial-state labels.

Plain Python + NumPy; this package never imports JAX.
"""

from gp_jax.pddl.domain import Action, Pddl, format_call, normalize_call, parse_call
from gp_jax.pddl.limits import LimitError, PddlLimits
from gp_jax.pddl.syntax import PddlError

__all__ = [
    "Action",
    "LimitError",
    "Pddl",
    "PddlError",
    "PddlLimits",
    "format_call",
    "normalize_call",
    "parse_call",
]
