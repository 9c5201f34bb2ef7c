"""Tests of gp_jax.checkpoint: the orbax Composite of TrainState and JSON metadata."""

from __future__ import annotations

import jax
import numpy as np
import optax
import pytest
from test_train_support import DAMAGE, damage_step, make_batch, tiny_config, tiny_layout

from gp_jax import checkpoint, train


@pytest.fixture(scope="module")
def state():
    batch = make_batch(np.random.default_rng(0))
    config = tiny_config()
    s = train.create_train_state(config, jax.random.PRNGKey(3), tiny_layout(), batch, 2)
    s, _ = train.make_steps(config, tiny_layout(), 2).train_step(s, batch)  # nonzero Adam state
    return jax.device_get(s)


def test_restore_with_template_gives_back_the_same_pytree(state, tmp_path):
    with checkpoint.Checkpointer(tmp_path) as ckpt:
        ckpt.save(1, state, {"note": "x", "list": [1, 2]})
        template = train.abstract_train_state(
            tiny_config(), tiny_layout(), make_batch(np.random.default_rng(1)), 2
        )
        restored, meta = ckpt.restore(template)
    assert meta == {"note": "x", "list": [1, 2]}
    assert isinstance(restored, train.TrainState)
    assert jax.tree.structure(restored) == jax.tree.structure(state)
    # optax's NamedTuple states come back as themselves, not as plain lists.
    adam = [
        s
        for s in jax.tree.leaves(
            restored.opt_state, is_leaf=lambda x: isinstance(x, optax.ScaleByAdamState)
        )
        if isinstance(s, optax.ScaleByAdamState)
    ]
    assert adam and int(adam[0].count) == 1
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(restored), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_latest_step_pruning_and_errors(state, tmp_path):
    with checkpoint.Checkpointer(tmp_path / "c", max_to_keep=2) as ckpt:
        assert ckpt.latest_step() is None
        with pytest.raises(checkpoint.CheckpointError, match="no checkpoint in"):
            ckpt.restore(state)
        small = {"w": np.arange(3.0)}
        for step in (1, 2, 3):
            ckpt.save(step, small, {"epoch": step})
        assert ckpt.all_steps() == [2, 3]
        assert ckpt.latest_step() == 3
        assert ckpt.restore_metadata(2) == {"epoch": 2}
        with pytest.raises(checkpoint.CheckpointError, match=r"step 1 .*available: \[2, 3\]"):
            ckpt.restore(small, step=1)
        restored, _ = ckpt.restore(small)
        np.testing.assert_array_equal(restored["w"], np.arange(3.0))
    assert checkpoint.read_metadata(tmp_path / "c") == {"epoch": 3}
    with pytest.raises(checkpoint.CheckpointError, match="does not exist"):
        checkpoint.read_metadata(tmp_path / "missing")


_SAVE_ON_TWO_DEVICES = """
import sys
import jax
import numpy as np
from gp_jax import checkpoint
assert jax.device_count() == 2, jax.devices()
mesh = jax.sharding.Mesh(np.array(jax.devices()), ("batch",))
sharded = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
tree = {"w": jax.device_put(np.arange(8.0), sharded), "n": jax.numpy.int32(3)}
with checkpoint.Checkpointer(sys.argv[1]) as ckpt:
    ckpt.save(1, tree, {"devices": 2})
"""


def test_a_checkpoint_saved_on_two_devices_restores_on_one(tmp_path):
    import os
    import subprocess
    import sys

    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2"
    env = dict(os.environ, XLA_FLAGS=flags)
    env["JAX_PLATFORMS"] = "cpu"
    subprocess.run(
        [sys.executable, "-c", _SAVE_ON_TWO_DEVICES, str(tmp_path / "c")],
        check=True,
        env=env,
        cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
    )
    template = {"w": jax.ShapeDtypeStruct((8,), np.float64), "n": np.int32(0)}
    with checkpoint.Checkpointer(tmp_path / "c", create=False) as ckpt:
        restored, meta = ckpt.restore(template)
    assert meta == {"devices": 2}
    np.testing.assert_array_equal(np.asarray(restored["w"]), np.arange(8.0))
    assert int(restored["n"]) == 3


def test_update_metadata_merges_in_place_and_keeps_the_state(state, tmp_path):
    with checkpoint.Checkpointer(tmp_path) as ckpt:
        ckpt.save(1, state, {"note": "x"})
        ckpt.save(2, state, {"note": "y"})
    new = checkpoint.update_metadata(tmp_path, {"temperatures": {"p": 2.0}})
    assert new == {"note": "y", "temperatures": {"p": 2.0}}
    assert checkpoint.read_metadata(tmp_path) == new
    assert checkpoint.read_metadata(tmp_path, 1) == {"note": "x"}
    template = train.abstract_train_state(
        tiny_config(), tiny_layout(), make_batch(np.random.default_rng(1)), 2
    )
    with checkpoint.Checkpointer(tmp_path, create=False) as ckpt:
        restored, meta = ckpt.restore(template)
    assert meta == new
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(restored), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint for step 7"):
        checkpoint.update_metadata(tmp_path, {}, step=7)


@pytest.fixture(scope="module")
def two_steps(state, tmp_path_factory):
    """A folder with the TrainState saved at steps 1 and 2 (metadata {"epoch": step})."""
    path = tmp_path_factory.mktemp("two_steps")
    with checkpoint.Checkpointer(path) as ckpt:
        for step in (1, 2):
            ckpt.save(step, state, {"epoch": step})
    return path


@pytest.mark.parametrize("how", list(DAMAGE))
def test_restore_falls_back_past_a_damaged_newest_step_saying_why(
    two_steps, state, tmp_path, capsys, how
):
    import shutil

    from gp_jax.train import distributed

    shutil.copytree(two_steps, tmp_path, dirs_exist_ok=True)
    damage_step(tmp_path / "2", how)
    template = train.abstract_train_state(
        tiny_config(), tiny_layout(), make_batch(np.random.default_rng(1)), 2
    )
    with checkpoint.Checkpointer(tmp_path, create=False) as ckpt:
        assert ckpt.latest_step() == 1
        restored, meta = ckpt.restore(template)
        assert meta == {"epoch": 1} and ckpt.damaged.keys() == {2}
        with pytest.raises(checkpoint.CheckpointError, match=r"step 2 in .* is damaged \("):
            ckpt.restore(template, step=2)
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(restored), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"warning: checkpoint step 2 in {tmp_path}")
    assert DAMAGE[how][1] in err[0] and err[0].endswith("skipped, step 1 is used instead")
    # the calibration's temperatures go into the step that restores, and so does a report
    assert checkpoint.update_metadata(tmp_path, {"t": 1})["epoch"] == 1
    assert checkpoint.read_metadata(tmp_path) == {"epoch": 1, "t": 1}
    assert distributed.last_complete_step(tmp_path) == 1

    shutil.rmtree(tmp_path / "1")  # the damaged step alone
    with (
        checkpoint.Checkpointer(tmp_path, create=False) as ckpt,
        pytest.raises(checkpoint.CheckpointError) as e,
    ):
        ckpt.restore(template)
    assert str(e.value).startswith(f"no complete checkpoint in {tmp_path}: step 2 is damaged (")
    assert f"Delete {tmp_path / '2'} and rerun the training" in str(e.value)
    assert distributed.last_complete_step(tmp_path) == 0


def test_a_step_without_a_file_list_restores_and_is_checked_for_the_rest(two_steps, tmp_path):
    """Steps written before steps listed their files' sizes."""
    import shutil

    shutil.copytree(two_steps, tmp_path, dirs_exist_ok=True)
    for step in ("1", "2"):
        (tmp_path / step / checkpoint.FILES).unlink()
    assert checkpoint.step_damage(tmp_path / "2") is None
    assert checkpoint.read_metadata(tmp_path) == {"epoch": 2}
    damage_step(tmp_path / "2", "no tree structure")
    assert checkpoint.read_metadata(tmp_path) == {"epoch": 1}


def test_a_checkpoint_folder_that_is_a_file_is_refused_before_training(tmp_path):
    """Not at the first save, an epoch later (a workdir whose checkpoints/ is a file)."""
    path = tmp_path / "checkpoints"
    path.write_text("mine")
    for create in (True, False):
        with pytest.raises(checkpoint.CheckpointError, match="checkpoints is a file, not a folder"):
            checkpoint.Checkpointer(path, create=create)
    assert path.read_text() == "mine"
