"""Tests of gp_jax.train.fit: logs, checkpoints, seeded epochs, resume, NaN detection."""

from __future__ import annotations

import glob
import json
import os
import warnings

import jax
import numpy as np
import pytest
from test_train_support import damage_step, make_batch, make_source, tiny_config, tiny_layout

from gp_jax import checkpoint, train
from gp_jax.pddl.combos import Layout

STEPS = 2  # batches per epoch
EPOCHS = 2
TOL = 0.0 if jax.default_backend() == "cpu" else 1e-6


def _fit(workdir, num_epochs, seen=None, config_overrides=None, **kwargs):
    config = tiny_config(num_epochs=num_epochs, **(config_overrides or {}))
    return train.fit(
        config,
        workdir,
        make_source(STEPS, seen),
        {"val": make_source(1)},
        tiny_layout(),
        steps_per_epoch=STEPS,
        metadata={"domain_hash": "abc123"},
        **kwargs,
    )


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("run_a")
    seen: list[int] = []
    with pytest.warns(UserWarning, match="NO PRETRAINED WEIGHTS"):
        state = _fit(workdir, EPOCHS, seen).state
    return workdir, jax.device_get(state), seen


def _records(workdir):
    with open(os.path.join(workdir, "metrics.jsonl"), encoding="utf-8") as f:
        return [json.loads(line) for line in f]


def test_fit_logs_every_step_and_every_split_per_epoch(uninterrupted):
    workdir, state, _ = uninterrupted
    assert int(state.step) == STEPS * EPOCHS
    records = _records(workdir)
    steps = [r["step"] for r in records if r["kind"] == "train_step"]
    assert steps == list(range(1, STEPS * EPOCHS + 1))
    epochs = [(r["epoch"], r["split"]) for r in records if r["kind"] == "epoch"]
    assert epochs == [(1, "train"), (1, "val"), (2, "train"), (2, "val")]
    for r in records:
        if r["kind"] == "epoch":
            assert np.isfinite(r["loss"]) and 0.0 <= r["overall_f1"] <= 1.0
            assert set(r["metrics"]) == {"closed", "in", "visible", "Overall", "Average"}
            assert r["num_examples"] == (2 * STEPS if r["split"] == "train" else 2)
    assert glob.glob(os.path.join(workdir, "tensorboard", "events.out.tfevents.*"))


def test_fit_passes_each_epoch_to_the_source_once(uninterrupted):
    _, _, seen = uninterrupted
    # The first call only peeks at the batch shapes.
    assert seen == [0, *range(EPOCHS)]


def test_fit_saves_one_checkpoint_per_epoch_with_metadata(uninterrupted):
    workdir, state, _ = uninterrupted
    ckpt = checkpoint.Checkpointer(os.path.join(workdir, "checkpoints"), create=False)
    assert ckpt.all_steps() == [1, 2]
    meta = ckpt.restore_metadata()
    ckpt.close()
    layout = tiny_layout()
    assert meta["propositions"] == list(layout.propositions)
    assert meta["predicates"] == list(layout.predicates)
    assert meta["objects"] == list(layout.objects)
    assert meta["table"] == layout.table.tolist()
    assert meta["prop_predicate"] == layout.prop_predicate.tolist()
    assert meta["prop_combination"] == layout.prop_combination.tolist()
    assert meta["domain_hash"] == "abc123"
    assert meta["backbone_weights_loaded"] is False and meta["backbone_weights"] is None
    assert meta["config"]["model"]["preset"] == "tiny"
    assert meta["epoch"] == 2 and meta["steps_per_epoch"] == STEPS


def test_training_from_scratch_by_design_is_quiet_but_recorded(tmp_path, recwarn):
    _fit(tmp_path, 1, config_overrides={"expect_pretrained": False})
    assert not [w for w in recwarn if "NO PRETRAINED" in str(w.message)]
    ckpt = checkpoint.Checkpointer(os.path.join(tmp_path, "checkpoints"), create=False)
    meta = ckpt.restore_metadata()
    ckpt.close()
    assert meta["backbone_weights_loaded"] is False


def test_resuming_after_an_epoch_ends_where_the_uninterrupted_run_ends(uninterrupted, tmp_path):
    workdir_a, state_a, _ = uninterrupted
    with pytest.warns(UserWarning, match="NO PRETRAINED"):
        _fit(tmp_path, 1)  # "killed" after epoch 1
    state_b = jax.device_get(_fit(tmp_path, EPOCHS).state)  # restarted with the same workdir
    assert int(state_b.step) == int(state_a.step)
    leaves_a = jax.tree_util.tree_leaves_with_path(state_a)
    leaves_b = jax.tree.leaves(state_b)
    assert len(leaves_a) == len(leaves_b)
    for (path, a), b in zip(leaves_a, leaves_b, strict=True):
        # Bitwise on CPU: the same seeds, rng and optimizer state give the same float
        # operations (GPU scatter-adds may reorder sums, hence the tolerance there).
        np.testing.assert_allclose(
            np.asarray(a), np.asarray(b), rtol=TOL, atol=TOL, err_msg=str(path)
        )
    # The log reads like one run: the same steps, losses within float tolerance.
    ra, rb = _records(workdir_a), _records(tmp_path)
    assert [(r["kind"], r["step"]) for r in ra] == [(r["kind"], r["step"]) for r in rb]
    for x, y in zip(ra, rb, strict=True):
        assert x["loss"] == pytest.approx(y["loss"], rel=TOL, abs=TOL)


def _original_preset_fit(workdir, source):
    """fit under the original preset's training choices (adapted BatchNorm statistics,
    absent objects scored, the summed loss) on the synthetic source."""
    config = tiny_config(num_epochs=EPOCHS, absent_objects="score", loss_reduction="sum")
    config.model.backbone.batch_norm = "adapted"
    with warnings.catch_warnings():  # NO PRETRAINED WEIGHTS, once per fresh run
        warnings.simplefilter("ignore", UserWarning)
        return train.fit(
            config, workdir, source, {"val": make_source(1)}, tiny_layout(), steps_per_epoch=STEPS
        )


def test_an_interrupted_original_preset_run_resumes_as_if_never_stopped(tmp_path):
    """Ctrl-C in the middle of epoch 2 (while a batch is read), then restarted: the adapted
    BatchNorm statistics and the summed loss resume exactly too (was the 20BN module's
    resume test, on generated records; the pipeline's per-epoch draws are checked in
    tests/test_data_records.py)."""
    whole = _original_preset_fit(tmp_path / "whole", make_source(STEPS))
    full = make_source(STEPS)

    def interrupted(epoch):
        for i, batch in enumerate(full(epoch)):
            if epoch == 1 and i == 1:
                raise KeyboardInterrupt
            yield batch

    with pytest.raises(KeyboardInterrupt):
        _original_preset_fit(tmp_path / "resumed", interrupted)
    rows = train.read_metrics(tmp_path / "resumed", "epoch")
    assert [r["epoch"] for r in rows] == [1, 1]  # train and val of epoch 1
    resumed = _original_preset_fit(tmp_path / "resumed", full)
    assert resumed.start_step == STEPS
    for a, b in zip(jax.tree.leaves(whole.state), jax.tree.leaves(resumed.state), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=TOL, atol=TOL)
    ra, rb = whole.epochs("val"), resumed.epochs("val")
    assert ra.keys() == rb.keys() == {1, 2}
    for e in ra:
        assert ra[e]["loss"] == pytest.approx(rb[e]["loss"], rel=1e-6)
        assert ra[e]["metrics"] == rb[e]["metrics"]


def test_fit_stops_on_a_non_finite_loss_naming_the_step(tmp_path):
    def source(seed):
        rng = np.random.default_rng(seed)
        batches = [make_batch(rng) for _ in range(STEPS)]
        batches[1] = dict(batches[1], boxes=np.full_like(batches[1]["boxes"], np.nan))
        return batches

    config = tiny_config(num_epochs=1)
    with (
        pytest.warns(UserWarning, match="NO PRETRAINED"),
        pytest.raises(train.NonFiniteLossError, match=r"at step 2 \(epoch 1\)"),
    ):
        train.fit(config, tmp_path, source, {}, tiny_layout(), steps_per_epoch=STEPS)
    # Nothing of the diverged epoch was checkpointed.
    assert checkpoint.Checkpointer(tmp_path / "checkpoints").latest_step() is None


def test_fit_refuses_a_workdir_of_another_domain(uninterrupted):
    workdir, _, _ = uninterrupted
    layout = tiny_layout()
    other = Layout.from_json(
        {**layout.to_json(), "propositions": [p + "x" for p in layout.propositions]}
    )
    with pytest.raises(ValueError, match="another domain"):
        train.fit(tiny_config(num_epochs=3), workdir, make_source(1), {}, other, steps_per_epoch=1)


def test_fit_trains_on_the_data_pipelines_batches(tmp_path):
    """fit with gp_jax.data.pipeline batches from in-memory records (JPEG frames)."""
    import io

    from PIL import Image
    from test_train_support import H, W, tiny_pddl

    from gp_jax.data import pipeline

    rng = np.random.default_rng(0)
    p = tiny_pddl()
    calls = p.action_calls()

    def jpeg():
        buf = io.BytesIO()
        Image.fromarray(rng.integers(0, 256, (H, W, 3), dtype=np.uint8)).save(buf, "JPEG")
        return buf.getvalue()

    examples = []
    for i in range(3):  # 3 examples, batch 2: the last batch is padded
        boxes = np.tile(np.array([2.0, 3.0, 20.0, 24.0], np.float32), (1, 3, 1))
        examples.append(
            {
                "id": str(i),
                "action": calls[i],
                "pre_frames": [jpeg()],
                "post_frames": [jpeg()],
                "pre_boxes": boxes,
                "post_boxes": boxes,
                "pre_present": np.ones((1, 3), bool),
                "post_present": np.array([[True, True, False]]),
                "labels": p.partial_states(calls[i]),
            }
        )
    cfg = pipeline.PipelineConfig(batch_size=2, height=H, width=W)
    eval_cfg = pipeline.PipelineConfig(batch_size=2, height=H, width=W, shuffle=False)
    steps_per_epoch = pipeline.num_batches(len(examples), cfg.batch_size)
    with pytest.warns(UserWarning, match="NO PRETRAINED"):
        state = train.fit(
            tiny_config(num_epochs=1),
            tmp_path,
            lambda epoch: pipeline.epoch_batches(examples, epoch, cfg),
            {"val": lambda epoch: pipeline.epoch_batches(examples, epoch, eval_cfg)},
            tiny_layout(),
            steps_per_epoch=steps_per_epoch,
        ).state
    assert int(state.step) == steps_per_epoch == 2
    val = [r for r in _records(tmp_path) if r.get("split") == "val"]
    assert val[0]["num_examples"] == 3  # the padded row is not counted


def test_fit_rejects_an_eval_split_named_train(tmp_path):
    with pytest.raises(ValueError, match="'train'"):
        train.fit(
            tiny_config(num_epochs=1),
            tmp_path,
            make_source(1),
            {"train": make_source(1)},
            tiny_layout(),
            steps_per_epoch=1,
        )


def test_fit_runs_each_evaluator_after_every_epoch_and_logs_it(tmp_path):
    seen = []

    def probe(state, steps):
        assert isinstance(steps, train.Steps)  # the run's own compiled steps
        seen.append(int(state.step))
        return {"steps_seen": float(state.step), "note": "probe"}

    with pytest.warns(UserWarning, match="NO PRETRAINED"):
        result = _fit(
            tmp_path, EPOCHS, evaluators={"probe": probe},
            final_sources={"test": make_source(1)}, final_evaluators={"once": probe},
        )  # fmt: skip
    assert seen == [STEPS * (e + 1) for e in range(EPOCHS)] + [STEPS * EPOCHS]
    rows = [r for r in train.read_metrics(tmp_path, "epoch") if r["split"] == "probe"]
    assert [(r["epoch"], r["steps_seen"], r["note"]) for r in rows] == [
        (e + 1, float(STEPS * (e + 1)), "probe") for e in range(EPOCHS)
    ]
    # fit returns what the callers need: the steps, the final records, the log in memory
    assert result.start_step == 0 and int(result.state.step) == STEPS * EPOCHS
    assert result.final["once"]["steps_seen"] == float(STEPS * EPOCHS)
    assert result.final["test"]["num_examples"] > 0 and result.final["test"]["seconds"] >= 0
    assert result.history == train.read_metrics(tmp_path)
    assert [r["split"] for r in result.history if r["kind"] == "final"] == ["test", "once"]
    assert list(result.epochs("probe")) == list(range(1, EPOCHS + 1))
    # a finished run evaluated again: nothing trained, the final records replaced
    again = _fit(tmp_path, EPOCHS, final_evaluators={"once": probe}, train=False)
    assert again.start_step == int(again.state.step) == STEPS * EPOCHS
    assert [r["split"] for r in train.read_metrics(tmp_path, "final")] == ["once"]
    with pytest.raises(ValueError, match="no checkpoint"):
        _fit(tmp_path / "none", 1, train=False)
    with pytest.raises(ValueError, match="may not be named 'train'"):
        _fit(tmp_path / "x", 1, evaluators={"train": probe})


def test_fit_into_a_workdir_another_run_holds_is_refused_before_writing(tmp_path):
    from test_workdir import hold

    from gp_jax import workdir

    proc, _ = hold(tmp_path)
    try:
        with pytest.raises(workdir.WorkdirError, match=f"in use by another run \\(pid {proc.pid}"):
            _fit(tmp_path, 1)
    finally:
        proc.communicate("")
    assert sorted(os.listdir(tmp_path)) == [workdir.LOCK_FILE]


def _damage_newest(ckpt_dir, how: str) -> None:
    newest = max(int(d) for d in os.listdir(ckpt_dir) if d.isdigit())
    damage_step(os.path.join(ckpt_dir, str(newest)), how)


@pytest.mark.parametrize("how", ["a truncated state file", "no metadata file", "no state folder"])
def test_resume_skips_a_damaged_newest_checkpoint_and_ends_as_if_never_damaged(
    uninterrupted, tmp_path, capsys, how
):
    """The newest of two steps damaged: the resume says so in one line, restarts from the
    step before it, moves the damaged folder aside when it saves that step again, and ends
    where the undamaged run ended."""
    import shutil

    workdir_a, state_a, _ = uninterrupted
    shutil.copytree(workdir_a, tmp_path, dirs_exist_ok=True)
    ckpt_dir = os.path.join(tmp_path, "checkpoints")
    _damage_newest(ckpt_dir, how)
    result = _fit(tmp_path, EPOCHS)
    assert result.start_step == STEPS  # from step 1
    warned = [x for x in capsys.readouterr().err.splitlines() if x.startswith("warning: ")]
    assert len(warned) == 2, warned
    assert warned[0].startswith(f"warning: checkpoint step 2 in {ckpt_dir} is damaged (")
    assert warned[0].endswith("skipped, step 1 is used instead")
    assert f"moved the damaged checkpoint step {ckpt_dir}/2 to {ckpt_dir}/2.damaged" in warned[1]
    assert sorted(os.listdir(ckpt_dir)) == ["1", "2", "2.damaged"]
    for a, b in zip(jax.tree.leaves(state_a), jax.tree.leaves(result.state), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=TOL, atol=TOL)
    assert [(r["kind"], r["step"]) for r in _records(tmp_path)] == [
        (r["kind"], r["step"]) for r in _records(workdir_a)
    ]


def test_a_damaged_only_checkpoint_stops_fit_and_predictor_naming_it(tmp_path):
    """One step, damaged: no silent fresh start over it, no traceback from orbax; the error
    names the step folder and the repair."""
    from gp_jax import infer

    with pytest.warns(UserWarning, match="NO PRETRAINED"):
        _fit(tmp_path, 1)
    ckpt_dir = os.path.join(tmp_path, "checkpoints")
    _damage_newest(ckpt_dir, "no metadata file")
    want = (
        f"no complete checkpoint in {ckpt_dir}: step 1 is damaged \\(metadata/metadata is "
        f"missing\\). Delete {ckpt_dir}/1 and rerun"
    )
    with pytest.raises(checkpoint.CheckpointError, match=want):
        _fit(tmp_path, 2)
    with pytest.raises(checkpoint.CheckpointError, match=want):
        infer.Predictor.restore(tmp_path)
    assert sorted(os.listdir(ckpt_dir)) == ["1"]


def test_predictor_restores_the_newest_complete_checkpoint(uninterrupted, tmp_path, capsys):
    import shutil

    from gp_jax import infer

    shutil.copytree(uninterrupted[0], tmp_path, dirs_exist_ok=True)
    _damage_newest(os.path.join(tmp_path, "checkpoints"), "a truncated state file")
    predictor = infer.Predictor.restore(tmp_path)
    assert predictor.metadata["epoch"] == 1
    assert "step 2 " in capsys.readouterr().err
    first = infer.Predictor.restore(uninterrupted[0], step=1)
    for a, b in zip(
        jax.tree.leaves(first.variables), jax.tree.leaves(predictor.variables), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(checkpoint.CheckpointError, match="step 2 in .* is damaged"):
        infer.Predictor.restore(tmp_path, step=2)
