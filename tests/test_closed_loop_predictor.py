"""PredictorPerceiver on a tiny random-weight Gridworld checkpoint: proposition order, static
fill, the experiment with a checkpoint, and clear errors for a bad checkpoint."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from configs import base as base_config
from gp_jax import checkpoint as ckpt_lib
from gp_jax import train
from gp_jax.closed_loop import GridworldWorld, PredictorPerceiver
from gp_jax.closed_loop.experiment import (
    ExperimentError,
    run_experiment,
)
from gp_jax.closed_loop.perceive import true_propositions
from gp_jax.envs.gridworld import load_pddl
from gp_jax.infer import Predictor
from gp_jax.pddl.combos import Layout

IMAGE_SIZE = 64


@pytest.fixture(scope="module")
def pddl():
    return load_pddl()


def closed_loop_config(**values):
    """``configs/closed_loop.py`` with ``values`` (one episode unless given), quiet."""
    from configs import closed_loop

    config = closed_loop.get_config()
    config.episodes, config.progress = 1, False
    for k, v in values.items():
        config[k] = v
    return config


def make_checkpoint(folder, pddl, extra):
    """A tiny checkpoint of pddl with random weights (shapes from eval_shape, no compile)."""
    layout = Layout.from_pddl(pddl)
    config = base_config.get_config("tiny")
    abstract = train.restore_template(config, layout, 1)
    rng = np.random.default_rng(0)

    def fill(path, leaf):
        name = jax.tree_util.keystr(path)
        if "var" in name or "scale" in name:
            return np.ones(leaf.shape, leaf.dtype)
        if np.issubdtype(leaf.dtype, np.floating):
            return (0.05 * rng.standard_normal(leaf.shape)).astype(leaf.dtype)
        return np.zeros(leaf.shape, leaf.dtype)

    state = jax.tree_util.tree_map_with_path(fill, abstract)
    meta = train.checkpoint_metadata(config, layout, steps_per_epoch=1, extra=extra)
    with ckpt_lib.Checkpointer(folder) as ckpt:
        ckpt.save(1, state, meta)
    return folder


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, pddl):
    folder = tmp_path_factory.mktemp("gridworld_ckpt") / "checkpoints"
    return make_checkpoint(folder, pddl, {"image_size": IMAGE_SIZE, "env": "gridworld"})


@pytest.fixture(scope="module")
def predictor(checkpoint):
    return Predictor.restore(checkpoint)


def test_perceived_probabilities_follow_the_domain_order_and_fill_statics(pddl, predictor):
    world = GridworldWorld(pddl, IMAGE_SIZE)
    state = world.states[777]
    perceiver = PredictorPerceiver(predictor, pddl, world.render, fill_static=False)
    probs = perceiver.perceive(state)
    assert probs.shape == (pddl.num_propositions,) and perceiver.unpredicted == ()
    image, boxes = world.render(true_propositions(pddl, state), pddl.objects)
    by_name = predictor.predict(image, dict(zip(pddl.objects, boxes.tolist(), strict=True)))
    expected = np.array([by_name[p] for p in pddl.propositions])
    np.testing.assert_allclose(probs, expected, rtol=1e-5, atol=1e-6)
    assert ((probs >= 0) & (probs <= 1)).all()

    # The reduced network (only the 19 combinations of the propositions read) is exact.
    filled_perceiver = PredictorPerceiver(predictor, pddl, world.render, static=world.fixed)
    filled = filled_perceiver.perceive(state)
    assert filled_perceiver._layout.num_combinations < predictor.layout.num_combinations  # reduced
    static = world.fixed
    np.testing.assert_array_equal(filled[static], pddl.initial_state[static].astype(float))
    np.testing.assert_allclose(filled[~static], probs[~static])


def test_experiment_with_a_checkpoint_reports_both_perceivers(tmp_path, checkpoint):
    config = closed_loop_config(episodes=2, checkpoint=str(checkpoint), project=True)
    config.loop.disturb, config.loop.max_steps, config.loop.max_nodes = 0.0, 2, 500
    out = run_experiment(config, tmp_path)
    report = (tmp_path / "report.md").read_text()
    for row in (
        "| closed | predictor | 2 |",
        "| open | predictor | 2 |",
        "| closed | perfect | 2 |",
    ):
        assert row in report
    assert "known map" in report
    assert (tmp_path / "episode.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out["summaries"]["closed/perfect"]["perception_errors_per_step"] == 0.0


def test_a_missing_or_invalid_checkpoint_gives_a_clear_error(tmp_path, pddl):
    import subprocess
    import sys
    from pathlib import Path

    with pytest.raises(ExperimentError, match="no such folder"):
        run_experiment(closed_loop_config(checkpoint=str(tmp_path / "nope")), tmp_path)
    (tmp_path / "a-file").write_text("x")
    with pytest.raises(ExperimentError, match="a-file: not a folder"):
        run_experiment(closed_loop_config(checkpoint=str(tmp_path / "a-file")), tmp_path)
    (tmp_path / "empty").mkdir()
    out = subprocess.run(
        [sys.executable, "-m", "experiments.closed_loop", "--checkpoint", str(tmp_path / "empty"),
         "--workdir", str(tmp_path)],
        cwd=Path(__file__).resolve().parents[1], capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2
    assert "error: --checkpoint" in out.stderr and "empty" in out.stderr
    other = make_checkpoint(tmp_path / "other", pddl, {"env": "twentybn"})
    with pytest.raises(ExperimentError, match="'twentybn' environment, not Gridworld"):
        run_experiment(closed_loop_config(checkpoint=str(other)), tmp_path)
