"""Closed-loop and open-loop execution of plans made from perceived states.

Closed loop, each step: perceive the true state, plan from the prediction
(`plan_from_prediction`), execute the plan's first action in the simulator, repeat
until the TRUE state satisfies the goal or the step budget ends. The agent stops by
itself when it finds no plan, or believes the goal already holds (empty plan).

Open loop (the baseline): perceive once, plan once, execute the whole plan blindly.

The simulator is the domain itself: `Pddl.is_applicable` / `Pddl.apply` on the true
state. An inapplicable action does nothing and counts as a failure. Faults, drawn
from seeded NumPy generators: an applicable action fails with probability
``fail`` (the state does not change); after each step the world is disturbed with
probability ``disturb`` (a `Disturber`, e.g. `GridworldWorld`).

Each episode draws its faults from ``SeedSequence([seed, index])``: the closed and
the open loop of one episode see the same fault draw for their k-th action.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Protocol

import numpy as np

from gp_jax.closed_loop.perceive import Perceiver
from gp_jax.pddl.planner import Planner, plan_from_prediction, state_to_bits

MODES = ("closed", "open")


class Disturber(Protocol):
    """``disturb(state bool [N], rng) -> (new state bool [N], name)``, or None if impossible."""

    def disturb(
        self, state: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, str] | None: ...


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """Fault rates, the step budget and the planner's settings.

    fail: probability that an applicable action fails (state unchanged).
    disturb: probability of a disturbance after each step.
    max_steps: actions an episode may try.
    threshold, band: of `plan_from_prediction` (probability >= threshold = true).
    strategy, max_nodes, time_limit: of `Planner.search`.
    max_retries: closed loop only; None = retry forever. Otherwise, once an action has
      been tried this many times in a row from one believed (thresholded) state and the
      agent still believes that state, it gives the action up for the rest of the
      episode and plans without it (an action a wrong perception keeps choosing, e.g.
      walking to the trophy "on the floor" while it lies in the chest); when no plan is
      left without the given-up actions, it forgets them all.
    """

    fail: float = 0.0
    disturb: float = 0.0
    max_steps: int = 60
    threshold: float = 0.5
    band: tuple[float, float] = (0.2, 0.8)
    strategy: str = "bfs"
    max_nodes: int = 50_000
    time_limit: float = 5.0
    max_retries: int | None = None

    def __post_init__(self) -> None:
        for name in ("fail", "disturb"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"LoopConfig.{name}: expected a probability in [0, 1], got {v}")
        if self.max_steps < 1:
            raise ValueError(f"LoopConfig.max_steps: expected >= 1, got {self.max_steps}")
        if self.max_retries is not None and self.max_retries < 1:
            raise ValueError(f"LoopConfig.max_retries: expected >= 1, got {self.max_retries}")


@dataclasses.dataclass(frozen=True)
class EpisodeSpec:
    """Where an episode starts: true start state bool [N], goal formula, its index.

    optimal: length of a shortest plan from the true start (BFS).
    """

    index: int
    start: np.ndarray
    goal: str
    optimal: int


@dataclasses.dataclass(frozen=True)
class StepRecord:
    """One step of an episode.

    state: bool [N] the true state before the step.
    probs: float [N] the perceived probabilities (None when the step did not perceive:
      open-loop steps after the first).
    errors: propositions whose thresholded prediction differs from the true state
      (NaN counts as false); -1 when the step did not perceive.
    plan: the plan followed from this step on.
    replanned: the plan differs from the continuation of the previous step's plan.
    applicable: the action's precondition held in the true state.
    fault: an injected failure made the (applicable) action do nothing.
    disturbance: the disturbance after the step (None: none).
    uncertain: precondition literals of the action predicted inside the uncertain band.
    seconds_perceive, seconds_plan: time spent (0 when not done in this step).
    banned: the actions given up on so far (`LoopConfig.max_retries`).
    """

    t: int
    state: np.ndarray
    probs: np.ndarray | None
    errors: int
    action: str | None
    plan: tuple[str, ...]
    replanned: bool
    applicable: bool
    fault: bool
    disturbance: str | None
    uncertain: tuple[tuple[str, float], ...]
    seconds_perceive: float
    seconds_plan: float
    banned: tuple[str, ...] = ()

    @property
    def failed(self) -> bool:
        """The action was tried and did nothing (inapplicable or faulted)."""
        return self.action is not None and (not self.applicable or self.fault)


@dataclasses.dataclass(frozen=True)
class Episode:
    """One episode; ``steps`` counts actions tried, ``reason`` says how it ended."""

    index: int
    mode: str
    perceiver: str
    goal: str
    start: np.ndarray
    final: np.ndarray
    success: bool
    reason: str
    records: tuple[StepRecord, ...]

    @property
    def steps(self) -> int:
        return sum(r.action is not None for r in self.records)

    @property
    def replans(self) -> int:
        return sum(r.replanned for r in self.records)

    @property
    def failed(self) -> int:
        return sum(r.failed for r in self.records)

    @property
    def faults(self) -> int:
        return sum(r.action is not None and r.applicable and r.fault for r in self.records)

    @property
    def inapplicable(self) -> int:
        return sum(r.action is not None and not r.applicable for r in self.records)

    @property
    def disturbances(self) -> int:
        return sum(r.disturbance is not None for r in self.records)

    @property
    def perception_errors(self) -> list[int]:
        """Wrong propositions at each step that perceived."""
        return [r.errors for r in self.records if r.errors >= 0]


def episode_streams(seed: int, index: int) -> tuple[np.random.Generator, np.random.Generator]:
    """(fault, disturbance) generators of one episode, the same for every mode."""
    fault_ss, disturb_ss = np.random.SeedSequence([int(seed), int(index)]).spawn(2)
    return np.random.default_rng(fault_ss), np.random.default_rng(disturb_ss)


class Executor:
    """Runs episodes of one planner (its `Pddl` is the simulator) under one `LoopConfig`.

    Args:
      planner: a `gp_jax.pddl.planner.Planner` compiled once for the domain.
      config: fault rates, budget, planner settings.
      disturber: where disturbances come from; None = no disturbances.
    """

    def __init__(
        self, planner: Planner, config: LoopConfig, disturber: Disturber | None = None
    ) -> None:
        if config.disturb > 0 and disturber is None:
            raise ValueError("Executor: config.disturb > 0 needs a disturber")
        self.planner = planner
        self.pddl = planner.pddl
        self.config = config
        self.disturber = disturber
        self._goal_terms: dict[str, tuple[tuple[int, int], ...]] = {}
        self._planners: dict[frozenset[str], Planner] = {}

    def goal_holds(self, state: np.ndarray, goal: str) -> bool:
        """Whether a goal formula holds in a complete state bool [N] (DNF compiled once)."""
        if goal not in self._goal_terms:
            self._goal_terms[goal] = self.planner.goal_terms(goal)
        bits = state_to_bits(state)
        return any(bits & p == p and not bits & n for p, n in self._goal_terms[goal])

    def _planner_without(self, banned: frozenset[str]) -> Planner:
        """The planner over every call but ``banned`` (compiled once per banned set)."""
        if not banned:
            return self.planner
        if banned not in self._planners:
            self._planners[banned] = self.planner.without(banned)
        return self._planners[banned]

    def _perceive(self, perceiver: Perceiver, state: np.ndarray):
        """(probabilities [N], believed-state key, seconds)."""
        t0 = time.perf_counter()
        probs = np.asarray(perceiver.perceive(state), dtype=np.float64)
        seconds = time.perf_counter() - t0
        key = (np.nan_to_num(probs, nan=0.0) >= self.config.threshold).tobytes()
        return probs, key, seconds

    def _plan(self, probs: np.ndarray, goal: str, banned: frozenset[str] = frozenset()):
        """(PredictedPlan, seconds) from the probabilities, without the ``banned`` calls."""
        c = self.config
        t0 = time.perf_counter()
        pp = plan_from_prediction(
            self._planner_without(banned),
            probs,
            goal,
            threshold=c.threshold,
            band=c.band,
            strategy=c.strategy,
            max_nodes=c.max_nodes,
            time_limit=c.time_limit,
        )
        return pp, time.perf_counter() - t0

    def _act(
        self, state: np.ndarray, action: str, fault_rng: np.random.Generator
    ) -> tuple[np.ndarray, bool, bool]:
        """Executes an action on the true state: (new state, applicable, fault)."""
        # One fault draw per action tried, applicable or not, keeps the fault streams of
        # the closed and the open loop aligned.
        fault = bool(fault_rng.random() < self.config.fail)
        applicable = self.pddl.is_applicable(state, action)
        if applicable and not fault:
            state = self.pddl.apply(state, action)
        return state, applicable, fault

    def _disturb(
        self, state: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, str | None]:
        if self.disturber is None or not rng.random() < self.config.disturb:
            return state, None
        out = self.disturber.disturb(state, rng)
        return (state, None) if out is None else out

    def run(self, spec: EpisodeSpec, perceiver: Perceiver, mode: str, seed: int) -> Episode:
        """One episode of ``mode`` ("closed" or "open") from ``spec``."""
        if mode not in MODES:
            raise ValueError(f"unknown mode '{mode}': expected one of {', '.join(MODES)}")
        fault_rng, disturb_rng = episode_streams(seed, spec.index)
        run = self._closed if mode == "closed" else self._open
        return run(spec, perceiver, fault_rng, disturb_rng)

    def _closed(self, spec, perceiver, fault_rng, disturb_rng) -> Episode:
        state = np.asarray(spec.start, dtype=bool).copy()
        records: list[StepRecord] = []
        previous: tuple[str, ...] | None = None
        stop = "step budget exhausted"
        retries = self.config.max_retries
        # How often in a row an action was tried from one believed state without any
        # perceived change, and the actions given up on (with max_retries).
        streak: dict[tuple[bytes, str], int] = {}
        banned: frozenset[str] = frozenset()
        last: tuple[bytes, str] | None = None
        for t in range(self.config.max_steps):
            if self.goal_holds(state, spec.goal):
                break
            probs, key, t_perc = self._perceive(perceiver, state)
            if last is None or last[0] != key:
                streak.clear()  # counts run "in a row" within one believed state
            elif retries is not None:
                streak[last] = streak.get(last, 0) + 1
                if streak[last] >= retries:
                    banned |= {last[1]}
            pp, t_plan = self._plan(probs, spec.goal, banned)
            if banned and pp.result.plan is None:
                # Given up on too much (faults can look like futility): start afresh.
                banned = frozenset()
                pp, t_more = self._plan(probs, spec.goal)
                t_plan += t_more
            errors = int((pp.state != state).sum())
            plan = tuple(pp.result.plan or ())
            if not plan:
                # The agent stops: no plan, or it believes the goal already holds.
                stop = (
                    "believed the goal reached"
                    if pp.result.plan is not None
                    else f"no plan: {pp.result.reason}"
                )
                records.append(_idle(t, state, probs, errors, t_perc, t_plan))
                break
            before = state
            state, applicable, fault = self._act(state, plan[0], fault_rng)
            state, disturbance = self._disturb(state, disturb_rng)
            records.append(
                StepRecord(
                    t=t,
                    state=before,
                    probs=probs,
                    errors=errors,
                    action=plan[0],
                    plan=plan,
                    replanned=previous is not None and plan != previous[1:],
                    applicable=applicable,
                    fault=fault,
                    disturbance=disturbance,
                    uncertain=tuple(pp.uncertain),
                    seconds_perceive=t_perc,
                    seconds_plan=t_plan,
                    banned=tuple(sorted(banned)),
                )
            )
            previous = plan
            last = (key, plan[0])
        return self._episode(spec, perceiver, "closed", state, stop, records)

    def _open(self, spec, perceiver, fault_rng, disturb_rng) -> Episode:
        state = np.asarray(spec.start, dtype=bool).copy()
        records: list[StepRecord] = []
        probs, _, t_perc = self._perceive(perceiver, state)
        pp, t_plan = self._plan(probs, spec.goal)
        errors = int((pp.state != state).sum())
        plan = tuple(pp.result.plan or ())
        if pp.result.plan is None:
            stop = f"no plan: {pp.result.reason}"
        elif not plan:
            stop = "believed the goal reached"
        elif len(plan) > self.config.max_steps:
            stop = "step budget exhausted"
        else:
            stop = "plan ended"
        if not plan:
            records.append(_idle(0, state, probs, errors, t_perc, t_plan))
        for t, action in enumerate(plan[: self.config.max_steps]):
            if self.goal_holds(state, spec.goal):
                break
            first = t == 0  # only the first step perceived and planned
            before = state
            state, applicable, fault = self._act(state, action, fault_rng)
            state, disturbance = self._disturb(state, disturb_rng)
            records.append(
                StepRecord(
                    t=t,
                    state=before,
                    probs=probs if first else None,
                    errors=errors if first else -1,
                    action=action,
                    plan=plan[t:],
                    replanned=False,
                    applicable=applicable,
                    fault=fault,
                    disturbance=disturbance,
                    uncertain=tuple(pp.uncertain) if first else (),
                    seconds_perceive=t_perc if first else 0.0,
                    seconds_plan=t_plan if first else 0.0,
                )
            )
        return self._episode(spec, perceiver, "open", state, stop, records)

    def _episode(self, spec, perceiver, mode, state, stop, records) -> Episode:
        success = self.goal_holds(state, spec.goal)
        return Episode(
            index=spec.index,
            mode=mode,
            perceiver=perceiver.name,
            goal=spec.goal,
            start=np.asarray(spec.start, dtype=bool),
            final=state,
            success=success,
            reason="goal reached" if success else stop,
            records=tuple(records),
        )


def _idle(t, state, probs, errors, t_perc, t_plan) -> StepRecord:
    """A step that perceived and planned but took no action (the agent stopped)."""
    return StepRecord(
        t=t,
        state=state,
        probs=probs,
        errors=errors,
        action=None,
        plan=(),
        replanned=False,
        applicable=False,
        fault=False,
        disturbance=None,
        uncertain=(),
        seconds_perceive=t_perc,
        seconds_plan=t_plan,
    )


@dataclasses.dataclass
class Skipped:
    """Start draws left out: the goal already held, or was unreachable from the true start."""

    trivial: int = 0
    unreachable: int = 0


def sample_episodes(
    planner: Planner,
    sample_state: Callable[[np.random.Generator], np.ndarray],
    n: int,
    seed: int,
    goals: Sequence[str] | None = None,
    max_draws: int | None = None,
) -> tuple[list[EpisodeSpec], Skipped]:
    """n episode starts: a random true start state and a goal from ``goals``.

    Draws whose goal already holds or is unreachable (BFS from the true start) are
    skipped and counted. ``goals`` defaults to the problem's ``:goal``.

    Raises RuntimeError when ``max_draws`` (default 50 n + 100) draws give fewer than n.
    """
    goals = list(goals) if goals else [planner.pddl.goal]
    if any(g is None for g in goals):
        raise ValueError(f"problem '{planner.pddl.problem_name}' has no :goal; pass goals")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x57A27]))
    skipped = Skipped()
    specs: list[EpisodeSpec] = []
    limit = max_draws if max_draws is not None else 50 * n + 100
    for _ in range(limit):
        if len(specs) == n:
            break
        start = np.asarray(sample_state(rng), dtype=bool)
        goal = goals[int(rng.integers(len(goals)))]
        result = planner.search(start, goal, strategy="bfs")
        if result.plan is None:
            skipped.unreachable += 1
        elif not result.plan:
            skipped.trivial += 1
        else:
            specs.append(EpisodeSpec(len(specs), start, goal, len(result.plan)))
    if len(specs) < n:
        raise RuntimeError(
            f"sample_episodes: only {len(specs)} of {n} usable starts in {limit} draws "
            f"(skipped {skipped.trivial} trivial, {skipped.unreachable} unreachable)"
        )
    return specs, skipped


def run_episodes(
    executor: Executor,
    specs: Iterable[EpisodeSpec],
    perceivers: Sequence[Perceiver],
    seed: int,
    modes: Sequence[str] = MODES,
    progress: Callable[[], None] | None = None,
) -> dict[tuple[str, str], list[Episode]]:
    """Every spec under every (mode, perceiver): ``{(mode, perceiver.name): episodes}``."""
    specs = list(specs)
    out: dict[tuple[str, str], list[Episode]] = {}
    for perceiver in perceivers:
        for mode in modes:
            eps = []
            for spec in specs:
                eps.append(executor.run(spec, perceiver, mode, seed))
                if progress is not None:
                    progress()
            out[(mode, perceiver.name)] = eps
    return out


def summarize(episodes: Sequence[Episode]) -> Mapping[str, float]:
    """Means over episodes (steps etc.) and over perceiving steps (errors, seconds).

    uncertain_actions: share of the actions planned right after a perception whose
    precondition had a literal predicted inside the uncertain band;
    inapplicable_if_uncertain / _if_certain: how often those / the others were inapplicable.
    """
    n = max(1, len(episodes))
    errors = [e for ep in episodes for e in ep.perception_errors]
    perceived = [r for ep in episodes for r in ep.records if r.errors >= 0]
    succ = [ep for ep in episodes if ep.success]
    # Planned actions (the open loop plans only its first) with and without a precondition
    # literal predicted inside the uncertain band: how often each was inapplicable.
    planned = [r for r in perceived if r.action is not None]
    unsure = [r for r in planned if r.uncertain]
    sure = [r for r in planned if not r.uncertain]

    def inapplicable_rate(rs: list[StepRecord]) -> float:
        return float(np.mean([not r.applicable for r in rs])) if rs else float("nan")

    return {
        "episodes": len(episodes),
        "success_rate": len(succ) / n,
        "mean_steps": sum(ep.steps for ep in episodes) / n,
        "mean_steps_success": (sum(ep.steps for ep in succ) / len(succ)) if succ else float("nan"),
        "mean_replans": sum(ep.replans for ep in episodes) / n,
        "mean_failed": sum(ep.failed for ep in episodes) / n,
        "mean_faults": sum(ep.faults for ep in episodes) / n,
        "mean_inapplicable": sum(ep.inapplicable for ep in episodes) / n,
        "mean_disturbances": sum(ep.disturbances for ep in episodes) / n,
        "perception_errors_per_step": float(np.mean(errors)) if errors else float("nan"),
        "steps_with_perception_error": (
            float(np.mean([e > 0 for e in errors])) if errors else float("nan")
        ),
        "uncertain_actions": len(unsure) / len(planned) if planned else float("nan"),
        "inapplicable_if_uncertain": inapplicable_rate(unsure),
        "inapplicable_if_certain": inapplicable_rate(sure),
        "seconds_per_perceive_plan": (
            float(np.median([r.seconds_perceive + r.seconds_plan for r in perceived]))
            if perceived
            else float("nan")
        ),
    }
