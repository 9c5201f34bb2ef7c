"""bfloat16 mixed precision (``config.dtype``): what runs in bfloat16, how close the step
stays to float32, and checkpoints that restore in either dtype (tiny model, CPU)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_train_support import make_batch, tiny_config, tiny_layout

from gp_jax import checkpoint, infer, model, train
from gp_jax import loss as loss_lib

STEPS_PER_EPOCH = 2  # as in the other training test files: shared compiled steps


@pytest.fixture(scope="module")
def setup():
    layout = tiny_layout()
    batch = make_batch(np.random.default_rng(0))
    state = train.create_train_state(
        tiny_config(), jax.random.PRNGKey(0), layout, batch, STEPS_PER_EPOCH
    )
    return layout, batch, state


def _loss_fn(net, layout, batch, batch_stats):
    """The train step's loss (DNF CE over valid entries) as a function of the params."""
    images, boxes, present = (
        jnp.reshape(batch[k], (-1, *batch[k].shape[2:])) for k in ("images", "boxes", "present")
    )

    def fn(params):
        props, valid, _ = model.proposition_logits(
            net, {"params": params, "batch_stats": batch_stats}, images, boxes, present, layout,
            train=True,
        )  # fmt: skip
        b = batch["labels"].shape[0]
        return loss_lib.dnf_cross_entropy(
            props.reshape(b, 2, -1), batch["labels"], None, layout.prop_predicate,
            entry_mask=valid.reshape(b, 2, -1),
        )  # fmt: skip

    return fn


def _eqns(jaxpr):
    """Every equation of a jaxpr, nested ones (pjit, custom_jvp, ...) included."""
    for eqn in jaxpr.eqns:
        yield eqn
        for p in eqn.params.values():
            for sub in p if isinstance(p, tuple | list) else (p,):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    yield from _eqns(inner)


def test_bfloat16_convolutions_and_matmuls_with_float32_logits(setup):
    layout, batch, state = setup
    net = train.build_net(tiny_config(dtype="bfloat16"), layout)
    fn = _loss_fn(net, layout, batch, state.batch_stats)
    jaxpr = jax.make_jaxpr(fn)(state.params)
    convs = [e for e in _eqns(jaxpr.jaxpr) if e.primitive.name == "conv_general_dilated"]
    dots = [e for e in _eqns(jaxpr.jaxpr) if e.primitive.name == "dot_general"]
    assert len(convs) >= 8 and len(dots) >= 4
    assert {v.aval.dtype for e in convs for v in e.invars} == {jnp.dtype("bfloat16")}
    # RoIAlign takes the bfloat16 feature map but interpolates in float32 at full precision
    # (its own choice, gp_jax.model.roi_align); every other matmul is bfloat16
    roi = [e for e in dots if e.params["precision"] is not None]
    rest = [e for e in dots if e.params["precision"] is None]
    assert roi and rest
    assert {v.aval.dtype for e in roi for v in e.invars} == {jnp.dtype("float32")}
    assert {v.aval.dtype for e in rest for v in e.invars} == {jnp.dtype("bfloat16")}
    assert jaxpr.out_avals[0].dtype == jnp.float32  # the loss


def test_bfloat16_loss_and_gradients_stay_close_to_float32(setup):
    """Tolerance: bfloat16 keeps 8 significant bits (relative rounding 2^-9 = 0.2%); the
    tiny network has about ten bfloat16 layers between the float32 parameters and the
    float32 loss, so errors of about 1% are expected. Loss within 2%, the whole gradient
    within 5% in L2 norm (cosine > 0.998); measured here: 0.2% and 0.9% (cosine 0.99996)."""
    layout, batch, state = setup
    out = {}
    for dtype in ("float32", "bfloat16"):
        net = train.build_net(tiny_config(dtype=dtype), layout)
        value, grads = jax.jit(jax.value_and_grad(_loss_fn(net, layout, batch, state.batch_stats)))(
            state.params
        )
        out[dtype] = (float(value), jax.flatten_util.ravel_pytree(grads)[0])
    (l32, g32), (l16, g16) = out["float32"], out["bfloat16"]
    assert g16.dtype == g32.dtype == jnp.float32  # gradients of the float32 parameters
    assert l16 == pytest.approx(l32, rel=2e-2)
    err = float(jnp.linalg.norm(g16 - g32) / jnp.linalg.norm(g32))
    cos = float(g16 @ g32 / (jnp.linalg.norm(g16) * jnp.linalg.norm(g32)))
    assert err < 5e-2 and cos > 0.998, (err, cos)


def test_bfloat16_step_keeps_parameters_and_optimizer_state_float32(setup):
    """The whole train step's output types, traced (not compiled: bfloat16 compiles are slow
    on CPU, and the numbers are the previous test's)."""
    layout, batch, state = setup
    steps = train.make_steps(tiny_config(dtype="bfloat16"), layout, STEPS_PER_EPOCH)
    new, m = jax.eval_shape(steps.train_step, state, batch)
    floats = [
        x.dtype
        for x in jax.tree.leaves((new.params, new.opt_state, new.batch_stats, m))
        if jnp.issubdtype(x.dtype, jnp.floating)
    ]
    assert len(floats) > 20 and set(floats) == {jnp.dtype("float32")}
    assert jax.tree.structure(new) == jax.tree.structure(state)


def test_checkpoints_record_the_dtype_and_restore_in_either(setup, tmp_path):
    layout, batch, state = setup
    config = tiny_config(dtype="bfloat16")
    meta = train.checkpoint_metadata(config, layout, steps_per_epoch=STEPS_PER_EPOCH)
    assert meta["dtype"] == "bfloat16"
    with checkpoint.Checkpointer(tmp_path / "checkpoints") as ckpt:
        ckpt.save(1, state, meta)
    trained_in = infer.Predictor.restore(tmp_path)
    as_float32 = infer.Predictor.restore(tmp_path, dtype="float32")
    assert (trained_in.net.dtype, as_float32.net.dtype) == (jnp.bfloat16, jnp.float32)
    for p in (trained_in, as_float32):
        assert {x.dtype for x in jax.tree.leaves(p.variables)} == {jnp.dtype("float32")}
    b = {k: batch[k][:, 0] for k in ("images", "boxes", "present")}
    p16 = trained_in.predict_batch(b["images"], b["boxes"], b["present"])
    p32 = as_float32.predict_batch(b["images"], b["boxes"], b["present"])
    assert p16.dtype == np.float32
    np.testing.assert_array_equal(np.isnan(p16), np.isnan(p32))
    np.testing.assert_allclose(p16, p32, atol=2e-2)
