"""Proposition <-> (predicate, argument combination) index maps.

M is the largest predicate arity. The combinations are all ordered tuples of
distinct objects of length 1..M, by length, then tuple order (first object
slowest). Every proposition n is one predicate applied to one combination, so
the network's logits `[C, P]` give proposition logits by a gather.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np

from gp_jax.pddl.domain import Pddl


@dataclasses.dataclass(frozen=True)
class Combinations:
    """Index maps between propositions [N] and the (combination, predicate) grid [C, P].

    table:            int32 [C, M]  object index per argument slot, -1 for an unused slot
    prop_predicate:   int32 [N]     predicate index of each proposition
    prop_combination: int32 [N]     combination index of each proposition
    valid:            bool  [C, P]  whether (c, p) is a proposition
    """

    objects: tuple[str, ...]
    predicates: tuple[str, ...]
    table: np.ndarray
    prop_predicate: np.ndarray
    prop_combination: np.ndarray
    valid: np.ndarray

    @classmethod
    def from_pddl(cls, pddl: Pddl) -> Combinations:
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
        valid = np.zeros((len(combos), len(pddl.predicates)), dtype=bool)
        for k in range(n):
            pred, args = pddl.proposition_parts(k)
            prop_predicate[k] = pred_index[pred]
            prop_combination[k] = index[tuple(obj_index[a] for a in args)]
            valid[prop_combination[k], prop_predicate[k]] = True
        return cls(pddl.objects, pddl.predicates, table, prop_predicate, prop_combination, valid)

    @property
    def max_arity(self) -> int:
        return self.table.shape[1]

    @property
    def num_combinations(self) -> int:
        return self.table.shape[0]

    @property
    def num_predicates(self) -> int:
        return len(self.predicates)

    @property
    def num_propositions(self) -> int:
        return len(self.prop_predicate)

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
