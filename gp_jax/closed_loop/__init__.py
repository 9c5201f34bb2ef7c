"""Closed-loop task planning on perceived states (the paper's third claim).

Perceive the symbolic state, plan, act, perceive again; re-plan when an action failed
or the world was disturbed. Parts:

* `perceive`: `TruePerceiver` (perfect), `PredictorPerceiver` (renders the true
  state and runs a trained `gp_jax.infer.Predictor`) and `ProjectedPerceiver`
  (snaps a prediction to the most likely consistent state).
* `executor`: `Executor` runs closed- and open-loop episodes in the simulator
  (`Pddl.is_applicable` / `Pddl.apply` on the true state) with seeded action
  failures and disturbances; `sample_episodes`, `run_episodes`, `summarize`.
* `gridworld`: `GridworldWorld`: consistent start states, disturbances, renderer.
* `report`: the Markdown report and the episode strip figure.
* `experiment`: the Gridworld experiment behind ``python -m experiments.closed_loop``.

```python
from gp_jax.envs.gridworld import load_pddl
from gp_jax.closed_loop import (
    Executor, GridworldWorld, LoopConfig, TruePerceiver, sample_episodes)
from gp_jax.pddl.planner import Planner
pddl = load_pddl(); world = GridworldWorld(pddl); planner = Planner(pddl)
ex = Executor(planner, LoopConfig(fail=0.2, disturb=0.05), disturber=world)
specs, skipped = sample_episodes(planner, world.sample_state, n=10, seed=0)
episode = ex.run(specs[0], TruePerceiver(pddl), "closed", seed=0)
```
"""

from __future__ import annotations

from gp_jax.closed_loop.executor import (
    MODES,
    Episode,
    EpisodeSpec,
    Executor,
    LoopConfig,
    Skipped,
    StepRecord,
    run_episodes,
    sample_episodes,
    summarize,
)
from gp_jax.closed_loop.gridworld import GridworldWorld
from gp_jax.closed_loop.perceive import (
    Perceiver,
    PredictorPerceiver,
    ProjectedPerceiver,
    TruePerceiver,
)

__all__ = [
    "MODES",
    "Episode",
    "EpisodeSpec",
    "Executor",
    "GridworldWorld",
    "LoopConfig",
    "Perceiver",
    "PredictorPerceiver",
    "ProjectedPerceiver",
    "Skipped",
    "StepRecord",
    "TruePerceiver",
    "run_episodes",
    "sample_episodes",
    "summarize",
]
