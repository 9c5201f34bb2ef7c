"""Proposition <-> (predicate, argument combination) index maps: :class:`Layout`.

M is the largest predicate arity. The combinations are all ordered tuples of
distinct objects of length 1..M, by length, then tuple order (first object
slowest). Every proposition n is one predicate applied to one combination, so
the network's logits `[C, P]` give proposition logits by a gather.

A :class:`Layout` is the one description of a domain that training, inference, the
closed loop and the benchmarks share: names plus index arrays, validated, hashable (a
static argument of jitted functions) and saved as JSON in the checkpoint metadata.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gp_jax.pddl.domain import Pddl

_JSON_KEYS = (
    "propositions",
    "predicates",
    "objects",
    "table",
    "prop_predicate",
    "prop_combination",
)


@dataclasses.dataclass(frozen=True, eq=False)
class Layout:
    """Index maps between propositions [N] and the (combination, predicate) grid [C, P].

    Attributes:
      propositions: N proposition strings, index order.
      predicates: P predicate names, index order.
      objects: O object names (box order of the batches).
      table: int32 [C, M] object index per argument slot, -1 for an unused slot.
      prop_predicate: int32 [N] predicate index of each proposition.
      prop_combination: int32 [N] combination index of each proposition.

    Two layouts are equal when their names and arrays are; the hash is computed once, so a
    layout is a cheap static argument of ``jax.jit``.
    """

    propositions: tuple[str, ...]
    predicates: tuple[str, ...]
    objects: tuple[str, ...]
    table: np.ndarray
    prop_predicate: np.ndarray
    prop_combination: np.ndarray

    def __post_init__(self) -> None:
        for name in ("propositions", "predicates", "objects"):
            object.__setattr__(self, name, tuple(str(s) for s in getattr(self, name)))
        for name in ("table", "prop_predicate", "prop_combination"):
            arr = np.asarray(getattr(self, name))
            if arr.dtype.kind not in "iu":
                raise ValueError(f"Layout.{name}: expected integers, got dtype {arr.dtype}")
            arr = arr.astype(np.int32)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        n, p, o = len(self.propositions), len(self.predicates), len(self.objects)
        if self.table.ndim != 2:
            raise ValueError(f"Layout.table: expected [C, M], got shape {self.table.shape}")
        if self.table.size and (self.table.min() < -1 or self.table.max() >= o):
            raise ValueError(
                f"Layout.table: object indices must be in [-1, {o}), got "
                f"[{self.table.min()}, {self.table.max()}]"
            )
        for name, bound in (("prop_predicate", p), ("prop_combination", self.table.shape[0])):
            arr = getattr(self, name)
            if arr.shape != (n,):
                raise ValueError(f"Layout.{name}: expected shape [{n}], got {arr.shape}")
            if n and (arr.min() < 0 or arr.max() >= bound):
                raise ValueError(f"Layout.{name}: indices must be in [0, {bound})")
        key = (
            self.propositions,
            self.predicates,
            self.objects,
            self.table.shape,
            self.table.tobytes(),
            self.prop_predicate.tobytes(),
            self.prop_combination.tobytes(),
        )
        object.__setattr__(self, "_key", key)
        object.__setattr__(self, "_hash", hash(key))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Layout):
            return NotImplemented
        return self is other or self._key == other._key  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return self._hash  # type: ignore[attr-defined]

    @classmethod
    def from_pddl(cls, pddl: Pddl) -> Layout:
        """Every argument combination of the domain's objects (16 for hand, a, b, c)."""
        arities = {p: pddl.arity(p) for p in pddl.predicates}
        repeated = [
            pddl.propositions[n]
            for n in range(pddl.num_propositions)
            if len(set(args := pddl.proposition_parts(n)[1])) != len(args)
        ]
        if repeated:
            raise ValueError(
                f"{len(repeated)} propositions repeat an object ({', '.join(repeated[:3])}, ...): "
                "the (combination, predicate) grid has distinct objects only; load the domain "
                "with distinct_arguments=True"
            )
        nullary = [p for p, a in arities.items() if a == 0]
        if nullary:
            raise ValueError(
                f"predicates without arguments ({', '.join(nullary)}) have no objects to look at "
                "in an image; give them an argument"
            )
        max_arity = max(arities.values(), default=1)
        n_obj = len(pddl.objects)
        num_combos = sum(math.perm(n_obj, k) for k in range(1, max_arity + 1))
        # Each combination is a row of the network's grid: a proposition per predicate.
        pddl.limits.check(
            "propositions", num_combos, f"the network's grid of domain '{pddl.domain_name}'",
            f"as many combinations of its {n_obj} objects taken up to {max_arity} at a time",
        )  # fmt: skip
        combos = [
            c for k in range(1, max_arity + 1) for c in itertools.permutations(range(n_obj), k)
        ]
        index = {c: i for i, c in enumerate(combos)}
        table = np.full((len(combos), max_arity), -1, dtype=np.int32)
        for i, c in enumerate(combos):
            table[i, : len(c)] = c
        obj_index = {o: i for i, o in enumerate(pddl.objects)}
        pred_index = {p: i for i, p in enumerate(pddl.predicates)}
        n = pddl.num_propositions
        prop_predicate = np.empty(n, dtype=np.int32)
        prop_combination = np.empty(n, dtype=np.int32)
        for k in range(n):
            pred, args = pddl.proposition_parts(k)
            prop_predicate[k] = pred_index[pred]
            prop_combination[k] = index[tuple(obj_index[a] for a in args)]
        return cls(
            pddl.propositions, pddl.predicates, pddl.objects, table, prop_predicate,
            prop_combination,
        )  # fmt: skip

    def select(self, propositions: Sequence[int] | np.ndarray | None = None) -> Layout:
        """The layout of some propositions (indices, default all) over only the combinations
        they use, in table order.

        The network computes each combination from its own boxes alone, so the selected
        layout gives the same logits for these propositions with less work: Gridworld's 40
        propositions use 33 of the 585 combinations of 9 objects up to arity 3.
        """
        keep = (
            np.arange(self.num_propositions)
            if propositions is None
            else np.asarray(propositions, np.int64).reshape(-1)
        )
        used, position = np.unique(self.prop_combination[keep], return_inverse=True)
        return Layout(
            propositions=[self.propositions[i] for i in keep],
            predicates=self.predicates,
            objects=self.objects,
            table=self.table[used],
            prop_predicate=self.prop_predicate[keep],
            prop_combination=position.reshape(-1),
        )

    @property
    def max_arity(self) -> int:
        """M."""
        return int(self.table.shape[1])

    @property
    def num_combinations(self) -> int:
        """C."""
        return int(self.table.shape[0])

    @property
    def num_predicates(self) -> int:
        """P."""
        return len(self.predicates)

    @property
    def num_propositions(self) -> int:
        """N."""
        return len(self.propositions)

    @property
    def valid(self) -> np.ndarray:
        """bool [C, P]: whether (c, p) is a proposition."""
        out = np.zeros((self.num_combinations, self.num_predicates), bool)
        out[self.prop_combination, self.prop_predicate] = True
        return out

    def gather(self, grid: Any) -> Any:
        """[..., C, P] -> [..., N]; works on NumPy and JAX arrays alike."""
        return grid[..., self.prop_combination, self.prop_predicate]

    def labels_to_grid(self, labels: np.ndarray) -> np.ndarray:
        """[..., 2, 2, N] (pre|post, pos|neg, N) -> [..., 2, C, 2, P]; unused cells are False."""
        labels = np.asarray(labels)
        by_sign = np.zeros(
            (*labels.shape[:-1], self.num_combinations, self.num_predicates), labels.dtype
        )  # [..., 2, 2, C, P]
        by_sign[..., self.prop_combination, self.prop_predicate] = labels
        return np.moveaxis(by_sign, -2, -3)

    def grid_to_labels(self, grid: np.ndarray) -> np.ndarray:
        """[..., 2, C, 2, P] -> [..., 2, 2, N], the inverse of `labels_to_grid`."""
        by_sign = np.moveaxis(np.asarray(grid), -3, -2)  # [..., 2, 2, C, P]
        return by_sign[..., self.prop_combination, self.prop_predicate]

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (lists), the inverse of :meth:`from_json`."""
        return {
            "propositions": list(self.propositions),
            "predicates": list(self.predicates),
            "objects": list(self.objects),
            "table": self.table.tolist(),
            "prop_predicate": self.prop_predicate.tolist(),
            "prop_combination": self.prop_combination.tolist(),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any], where: str = "metadata") -> Layout:
        """Rebuilds a layout from :meth:`to_json` output; ``where`` names the source in errors."""
        missing = [k for k in _JSON_KEYS if k not in data]
        if missing:
            raise ValueError(f"{where}: missing layout keys {missing}")
        table = np.asarray(data["table"], np.int64).reshape(len(data["table"]), -1)
        try:
            return cls(
                propositions=tuple(data["propositions"]),
                predicates=tuple(data["predicates"]),
                objects=tuple(data["objects"]),
                table=table,
                prop_predicate=np.asarray(data["prop_predicate"], np.int64),
                prop_combination=np.asarray(data["prop_combination"], np.int64),
            )
        except ValueError as e:
            raise ValueError(f"{where}: {e}") from e
