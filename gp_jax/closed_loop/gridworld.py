"""The Gridworld as a simulator for the closed loop: start states, disturbances, rendering.

Disturbances are changes of the world that no action of the agent caused. Each one is
a consistent state change: applied to a consistent Gridworld state (the sampler's
`consistent_states`), it gives another consistent state, which satisfies the domain's
axioms (checked with `Pddl.satisfies_axioms` every time):

* ``drop(m)``: the held thing m falls onto the floor of the agent's room; the agent
  does not stand at it (it is no longer reachable).
* ``close(l)``: an open door or chest swings shut; things in a closed chest are out
  of reach.
* ``wander``: the agent steps away from whatever it stood at, into the middle of its
  room; only held things stay reachable.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gp_jax.envs.gridworld.render import render
from gp_jax.envs.gridworld.sampler import consistent_states
from gp_jax.pddl import Pddl

# The side the closed loop renders at when neither its config nor a checkpoint names one
# (Gridworld's training frames are `gp_jax.envs.gridworld.dataset.IMAGE_SIZE`, which a
# checkpoint records as its input size).
RENDER_SIZE = 128


class GridworldWorld:
    """Start states, disturbances and a renderer for the Gridworld domain.

    Args:
      pddl: the Gridworld domain and problem (`gp_jax.envs.gridworld.load_pddl()`).
      image_size: side of rendered images in pixels.
    """

    def __init__(self, pddl: Pddl, image_size: int = RENDER_SIZE) -> None:
        self.pddl = pddl
        self.image_size = int(image_size)
        self.states = consistent_states(pddl)  # bool [S, N]
        self._consistent = {s.tobytes() for s in self.states}
        # The map: propositions with one value in every consistent state (bool [N]).
        self.fixed = self.states.all(axis=0) | ~self.states.any(axis=0)

        def of(t: str) -> list[str]:
            return [o for o in pddl.objects if pddl.is_of_type(o, t)]

        self.agent = of("actor")[0]
        self.hand = of("gripper")[0]
        self.rooms = of("location")
        self.movables = of("movable")
        self.lockables = of("lockable")
        self.containers = of("container")

    def is_consistent(self, state: np.ndarray) -> bool:
        """Whether a state bool [N] is one of the enumerated consistent Gridworld states."""
        return np.asarray(state, dtype=bool).tobytes() in self._consistent

    def sample_state(self, rng: np.random.Generator) -> np.ndarray:
        """A consistent state bool [N], uniformly among all of them."""
        return self.states[rng.integers(len(self.states))].copy()

    def render(self, true_props: Sequence[str], objects: Sequence[str]):
        """``(image uint8 [H, W, 3], boxes float32 [O, 4])`` (a `perceive.Renderer`)."""
        return render(true_props, size=self.image_size, objects=objects)

    def _idx(self, prop: str) -> int:
        return self.pddl.index(prop)

    def disturbances(self, state: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """Every disturbance possible in a consistent state, as (name, new state bool [N])."""
        s = np.asarray(state, dtype=bool)
        i = self._idx
        out: list[tuple[str, np.ndarray]] = []
        room = next(r for r in self.rooms if s[i(f"in({self.agent}, {r})")])
        for m in self.movables:
            if s[i(f"in({m}, {self.hand})")]:
                t = s.copy()
                t[i(f"in({m}, {self.hand})")] = False
                t[i(f"in({m}, {room})")] = True
                t[i(f"reachable({m})")] = False
                out.append((f"drop({m})", t))
        for lk in self.lockables:
            if not s[i(f"closed({lk})")]:
                t = s.copy()
                t[i(f"closed({lk})")] = True
                if lk in self.containers:
                    for m in self.movables:
                        if s[i(f"in({m}, {lk})")]:
                            t[i(f"reachable({m})")] = False
                out.append((f"close({lk})", t))
        held = {m for m in self.movables if s[i(f"in({m}, {self.hand})")]}
        reach = [x for x in (*self.lockables, *self.movables) if s[i(f"reachable({x})")]]
        if any(x not in held for x in reach):
            t = s.copy()
            for x in reach:
                if x not in held:
                    t[i(f"reachable({x})")] = False
            out.append(("wander", t))
        return out

    def disturb(self, state: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, str] | None:
        """One disturbance drawn uniformly among the possible ones; None when none is possible.

        Raises RuntimeError if the disturbed state breaks an axiom (a bug in this module).
        """
        options = self.disturbances(state)
        if not options:
            return None
        name, new = options[rng.integers(len(options))]
        if not self.pddl.satisfies_axioms(new):
            raise RuntimeError(
                f"gridworld disturbance {name} broke the axiom "
                f"{self.pddl.violated_axiom(new)}: bug in gp_jax.closed_loop.gridworld"
            )
        return new, name
