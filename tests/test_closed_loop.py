"""Closed loop: it recovers from failures the open loop cannot, faults and disturbances are
consistent and seeded, the report and the figure are written."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from configs import closed_loop as closed_loop_config
from gp_jax.closed_loop import (
    EpisodeSpec,
    Executor,
    GridworldWorld,
    LoopConfig,
    ProjectedPerceiver,
    TruePerceiver,
    run_episodes,
    sample_episodes,
    summarize,
)
from gp_jax.closed_loop.experiment import run_experiment
from gp_jax.closed_loop.report import frequent_errors
from gp_jax.envs.gridworld import load_pddl
from gp_jax.pddl.planner import Planner


@pytest.fixture(scope="module")
def pddl():
    return load_pddl()


@pytest.fixture(scope="module")
def world(pddl):
    return GridworldWorld(pddl, image_size=64)


@pytest.fixture(scope="module")
def planner(pddl):
    return Planner(pddl)


@pytest.fixture(scope="module")
def specs(planner, world):
    return sample_episodes(planner, world.sample_state, n=40, seed=0)


def actions_and_outcomes(episode):
    return [(r.action, r.applicable, r.fault, r.disturbance) for r in episode.records]


def test_every_disturbance_keeps_the_gridworld_consistent(pddl, world):
    kinds = set()
    for state in world.states:
        for name, new in world.disturbances(state):
            kinds.add(name.split("(")[0])
            assert (new != state).any(), name
            assert world.is_consistent(new), name
            assert pddl.satisfies_axioms(new), (name, pddl.violated_axiom(new))
    assert kinds == {"drop", "close", "wander"}


def test_the_fixed_propositions_are_the_map_of_the_problem(pddl, world):
    names = {pddl.propositions[i] for i in np.flatnonzero(world.fixed)}
    assert {"connects(door, room_a, room_b)", "matches(chest_key, chest)"} <= names
    assert {"in(chest, room_b)", "in(door, room_a)", "in(agent, hand)"} <= names
    assert not names & {"in(trophy, chest)", "closed(door)", "reachable(door)"}
    np.testing.assert_array_equal(world.states[:, world.fixed][0], pddl.initial_state[world.fixed])


def test_sampled_starts_are_reachable_non_trivial_and_skips_are_counted(planner, specs):
    episodes, skipped = specs
    assert len(episodes) == 40 and skipped.trivial > 0 and skipped.unreachable > 0
    for spec in episodes:
        result = planner.search(spec.start, spec.goal)
        assert result.plan is not None and len(result.plan) == spec.optimal > 0


def test_true_perceiver_gives_the_state_as_probabilities(pddl, world):
    state = world.states[123]
    probs = TruePerceiver(pddl).perceive(state)
    assert probs.dtype == np.float64
    np.testing.assert_array_equal(probs, state.astype(float))


def test_projection_snaps_a_prediction_to_the_most_likely_consistent_state(pddl, world):
    state = world.states[2024]
    perfect = ProjectedPerceiver(TruePerceiver(pddl), pddl, world.fixed)
    np.testing.assert_array_equal(perfect.perceive(state), state.astype(float))

    class Unsure:
        name = "unsure"

        def perceive(self, s):
            probs = np.where(s, 0.9, 0.1)
            # A second thing in the hand and a held thing also on the floor: breaks axioms.
            probs[pddl.index("in(door_key, hand)")] = 0.6
            probs[pddl.index("in(trophy, room_a)")] = 0.55
            probs[pddl.index("locked(door)")] = np.nan  # not predicted: ignored
            return probs

    held = next(s for s in world.states if s[pddl.index("in(trophy, hand)")])
    believed = Unsure().perceive(held) >= 0.5
    assert not pddl.satisfies_axioms(believed)
    projected = ProjectedPerceiver(Unsure(), pddl, world.fixed).perceive(held)
    assert world.is_consistent(projected.astype(bool))
    changeable = ~np.asarray(pddl.static) & (
        np.arange(pddl.num_propositions) != pddl.index("locked(door)")
    )
    np.testing.assert_array_equal(projected.astype(bool)[changeable], held[changeable])


def _log_likelihood(probs: np.ndarray, states: np.ndarray) -> np.ndarray:
    """[B] log-likelihood of states bool [B, N] under probs [N] (the decoder's clamp)."""
    from gp_jax.pddl import consistent

    known = ~np.isnan(probs)
    q = np.clip(np.where(known, probs, 0.5), consistent.EPS, 1 - consistent.EPS)
    return np.where(states, np.log(q), np.log1p(-q))[:, known].sum(axis=1)


def test_projection_is_at_least_as_likely_as_the_best_enumerated_state(pddl, world):
    """200 random predictions of the changeable propositions (the map from :init, as the
    closed loop perceives it): the projection never breaks a clause and is never less
    likely than the best of the enumerated consistent states: it is that state."""
    from gp_jax.pddl import consistent

    rng = np.random.default_rng(0)
    init = np.asarray(pddl.initial_state, float)

    class Given:
        name = "given"
        probs = init

        def perceive(self, s):
            return self.probs

    inner = Given()
    projection = ProjectedPerceiver(inner, pddl, world.fixed)
    same = 0
    for _ in range(200):
        inner.probs = np.where(world.fixed, init, rng.random(pddl.num_propositions))
        got = projection.perceive(world.states[0]).astype(bool)
        assert not consistent.breaks_axioms(pddl, got[None])[0]
        assert np.array_equal(got[world.fixed], init[world.fixed].astype(bool))
        enumerated = _log_likelihood(inner.probs, world.states)
        mine = _log_likelihood(inner.probs, got[None])[0]
        assert mine >= enumerated.max() - 1e-6
        same += bool(np.array_equal(got, world.states[np.argmax(enumerated)]))
    # with the map fixed, the axioms (each thing somewhere, ...) allow exactly those states
    assert same == 200


def test_closed_loop_recovers_from_failures_where_the_open_loop_does_not(pddl, planner, specs):
    executor = Executor(planner, LoopConfig(fail=0.3, max_steps=60))
    results = run_episodes(executor, specs[0], [TruePerceiver(pddl)], seed=0)
    closed, opened = results[("closed", "perfect")], results[("open", "perfect")]
    assert all(ep.success for ep in closed)
    assert not all(ep.success for ep in opened)
    # The closed loop saw failures and re-planned around them; each step took one action.
    assert sum(ep.faults for ep in closed) > 0 and sum(ep.replans for ep in closed) > 0
    assert all(ep.inapplicable == 0 for ep in closed)  # perfect perception: always applicable
    for ep in closed:
        assert ep.steps == len(ep.records) and ep.steps >= next(
            s.optimal for s in specs[0] if s.index == ep.index
        )
    s = summarize(closed)
    assert s["success_rate"] == 1.0 and s["perception_errors_per_step"] == 0.0


def test_open_loop_without_faults_executes_the_shortest_plan(pddl, planner, specs):
    executor = Executor(planner, LoopConfig(fail=0.0))
    for spec in specs[0][:10]:
        ep = executor.run(spec, TruePerceiver(pddl), "open", seed=0)
        assert ep.success and ep.steps == spec.optimal and ep.failed == 0


def test_without_faults_the_closed_loop_follows_its_first_plan(pddl, planner, specs):
    results = run_episodes(
        Executor(planner, LoopConfig()), specs[0], [TruePerceiver(pddl)], 0, modes=("closed",)
    )
    for ep, spec in zip(results[("closed", "perfect")], specs[0], strict=True):
        assert ep.success and ep.replans == 0 and ep.steps == spec.optimal


def test_a_failing_action_leaves_the_state_unchanged(pddl, planner, specs):
    executor = Executor(planner, LoopConfig(fail=1.0, max_steps=5))
    spec = specs[0][0]
    ep = executor.run(spec, TruePerceiver(pddl), "closed", seed=0)
    assert not ep.success and ep.reason == "step budget exhausted"
    assert ep.steps == 5 and ep.faults == 5 and ep.failed == 5
    np.testing.assert_array_equal(ep.final, spec.start)
    assert all(r.action == ep.records[0].action for r in ep.records)  # it retried


class StalePerceiver:
    """Always reports the state it saw first: a perceiver that does not track the world."""

    name = "stale"

    def __init__(self, first: np.ndarray):
        self.first = np.asarray(first, dtype=float)

    def perceive(self, state: np.ndarray) -> np.ndarray:
        return self.first


def test_an_inapplicable_action_does_nothing_and_counts_as_a_failure(pddl, planner, specs):
    spec = next(s for s in specs[0] if s.optimal >= 2)
    executor = Executor(planner, LoopConfig(fail=0.0, max_steps=4))
    ep = executor.run(spec, StalePerceiver(spec.start), "closed", seed=0)
    # The first action works; believing nothing changed, the agent repeats it.
    first = ep.records[0]
    assert first.applicable and not first.failed
    assert all(r.action == first.action for r in ep.records)
    assert ep.inapplicable == ep.failed == 3 and not ep.success
    # The perception errors are exactly the propositions the first action changed.
    after = pddl.apply(spec.start, first.action)
    changed = int((after != spec.start).sum())
    assert ep.perception_errors == [0, changed, changed, changed]
    expected = {
        f"{pddl.propositions[n]} predicted {'false' if after[n] else 'true'}": 3
        for n in np.flatnonzero(after != spec.start)
    }
    assert dict(frequent_errors([ep], pddl, k=100)) == expected


class TrophyOnTheFloorToo:
    """Perfect, except that a trophy in the chest is also seen on the chest's floor (the
    mistake a briefly trained Gridworld classifier makes)."""

    name = "trophy-on-floor"

    def __init__(self, pddl):
        self.pddl = pddl

    def perceive(self, state):
        probs = state.astype(float)
        if state[self.pddl.index("in(trophy, chest)")]:
            probs[self.pddl.index("in(trophy, room_b)")] = 0.9
        return probs


def test_giving_up_a_futile_action_gets_around_a_persistent_perception_error(pddl, planner):
    start = EpisodeSpec(0, pddl.initial_state, pddl.goal, 16)
    perceiver = TrophyOnTheFloorToo(pddl)
    stuck = Executor(planner, LoopConfig(fail=0.2)).run(start, perceiver, "closed", 0)
    # Without giving up, the agent repeats one futile (inapplicable) action to the end.
    assert not stuck.success and stuck.reason == "step budget exhausted"
    last = [r.action for r in stuck.records[-20:]]
    assert len(set(last)) == 1 and not any(r.applicable for r in stuck.records[-20:])
    ex = Executor(planner, LoopConfig(fail=0.2, max_retries=3))
    ep = ex.run(start, perceiver, "closed", 0)
    assert ep.success and ep.records[-1].action == "pick(trophy, chest)"
    assert last[0] in ep.records[-1].banned
    assert [r.action for r in ep.records].count(last[0]) == 3


def test_disturbances_happen_and_the_closed_loop_still_succeeds(pddl, planner, world, specs):
    executor = Executor(planner, LoopConfig(fail=0.2, disturb=0.3, max_steps=80), world)
    results = run_episodes(
        executor, specs[0][:20], [TruePerceiver(pddl)], seed=1, modes=("closed",)
    )
    eps = results[("closed", "perfect")]
    assert sum(ep.disturbances for ep in eps) > 0
    assert all(ep.success for ep in eps)
    for ep in eps:  # every true state along the way is consistent
        assert all(world.is_consistent(r.state) for r in ep.records)
        assert world.is_consistent(ep.final)


def test_same_seed_same_episodes_and_another_seed_differs(pddl, planner, world):
    executor = Executor(planner, LoopConfig(fail=0.3, disturb=0.2), world)

    def run(seed):
        specs, _ = sample_episodes(planner, world.sample_state, n=10, seed=seed)
        res = run_episodes(executor, specs, [TruePerceiver(pddl)], seed=seed)
        return specs, {k: [actions_and_outcomes(e) for e in v] for k, v in res.items()}

    specs_a, a = run(3)
    specs_b, b = run(3)
    specs_c, c = run(4)
    assert all(
        (x.start == y.start).all() and x.goal == y.goal
        for x, y in zip(specs_a, specs_b, strict=True)
    )
    assert a == b and a != c


def test_closed_and_open_loop_share_the_fault_draws(pddl, planner, specs):
    # With perfect perception and no failures before it, the k-th action of both loops
    # sees the same fault draw: their first actions fail or succeed together.
    executor = Executor(planner, LoopConfig(fail=0.5))
    for spec in specs[0][:15]:
        c = executor.run(spec, TruePerceiver(pddl), "closed", seed=7)
        o = executor.run(spec, TruePerceiver(pddl), "open", seed=7)
        assert c.records[0].action == o.records[0].action
        assert c.records[0].fault == o.records[0].fault


def test_bad_loop_settings_are_rejected(planner):
    with pytest.raises(ValueError, match="fail"):
        LoopConfig(fail=1.5)
    with pytest.raises(ValueError, match="disturber"):
        Executor(planner, LoopConfig(disturb=0.1))
    with pytest.raises(ValueError, match="unknown mode"):
        Executor(planner, LoopConfig()).run(None, None, "sideways", 0)  # type: ignore[arg-type]


def test_a_bad_goal_gives_a_clear_error(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    out = subprocess.run(
        [sys.executable, "-m", "experiments.closed_loop", "--goal", "(in trophy nowhere)",
         "--workdir", str(tmp_path)],
        cwd=Path(__file__).resolve().parents[1], capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2
    err = out.stderr
    assert "--goal '(in trophy nowhere)'" in err and "undeclared object 'nowhere'" in err


def test_experiment_writes_the_report_and_a_valid_png(tmp_path):
    config = closed_loop_config.get_config()
    config.episodes, config.loop.fail, config.loop.disturb, config.progress = 12, 0.3, 0.05, False
    out = run_experiment(config, tmp_path)
    report = (tmp_path / "report.md").read_text()
    assert "| closed | perfect | 12 |" in report and "| open | perfect | 12 |" in report
    assert "only the perfect (true-state) perceiver" in report
    assert out["summaries"]["closed/perfect"]["success_rate"] == 1.0
    with Image.open(tmp_path / "episode.png") as im:
        im.verify()
        assert im.format == "PNG"
    lines = (tmp_path / "episodes.jsonl").read_text().splitlines()
    assert len(lines) == 24
    # Same config, same figures (timings aside).
    again = run_experiment(config.copy_and_resolve_references(), tmp_path / "again")
    for key, summary in out["summaries"].items():
        untimed = {k: v for k, v in summary.items() if not k.startswith("seconds")}
        np.testing.assert_equal(untimed, {k: again["summaries"][key][k] for k in untimed})
