"""PredicateNet: shapes, validity, once-per-image backbone, frozen backbone, box channels."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gp_jax import model

B, H, W, NOBJ, P = 2, 32, 48, 4, 5
# Unary, binary, and a deliberately unused combination (all slots -1).
COMBOS = np.array(
    [[0, -1], [1, -1], [2, -1], [3, -1], [0, 1], [1, 0], [2, 3], [3, 1], [-1, -1]], np.int32
)
PRESENT = np.array([[True, True, True, False], [True, True, True, True]])


def _inputs(seed: int = 0):
    rng = np.random.default_rng(seed)
    images = model.normalize_images(rng.integers(0, 256, (B, H, W, 3), dtype=np.uint8))
    xy = rng.uniform(0, 24, (B, NOBJ, 2))
    wh = rng.uniform(4, 20, (B, NOBJ, 2))
    boxes = np.concatenate([xy, xy + wh], -1).astype(np.float32)
    return images, jnp.asarray(boxes), jnp.asarray(PRESENT), jnp.asarray(COMBOS)


def expected_valid(present: np.ndarray, combos: np.ndarray) -> np.ndarray:
    valid = np.zeros((len(present), len(combos)), bool)
    for b in range(len(present)):
        for c, combo in enumerate(combos):
            used = [o for o in combo if o >= 0]
            valid[b, c] = bool(used) and all(present[b, o] for o in used)
    return valid


@pytest.fixture(scope="module")
def tiny():
    cfg = model.model_config("tiny")
    net = model.build_model(cfg, num_predicates=P)
    inputs = _inputs()
    variables = jax.jit(net.init)(jax.random.key(0, impl="rbg"), *inputs)  # rbg: fast compile
    # Non-zero residual scales in the head, so that every input channel reaches the logits.
    variables = jax.tree_util.tree_map_with_path(
        lambda path, x: (
            jnp.ones_like(x) if "bn3" in jax.tree_util.keystr(path) and x.ndim == 1 else x
        ),
        variables,
    )
    apply = jax.jit(net.apply, static_argnames="train")
    return cfg, net, variables, inputs, apply


def test_logits_and_validity_shapes_and_mask(tiny):
    _, _, variables, inputs, apply = tiny
    logits, valid = apply(variables, *inputs)
    assert logits.shape == (B, len(COMBOS), P) and logits.dtype == jnp.float32
    assert valid.shape == (B, len(COMBOS)) and valid.dtype == jnp.bool_
    want = expected_valid(PRESENT, COMBOS)
    np.testing.assert_array_equal(np.asarray(valid), want)
    # Combinations naming the absent object 3 of image 0 are invalid; so is the empty one.
    assert not np.asarray(valid)[0, [3, 6, 7, 8]].any() and np.asarray(valid)[1, :8].all()
    logits = np.asarray(logits)
    assert np.all(logits[~want] == 0.0) and np.all(np.isfinite(logits))
    assert np.abs(logits[want]).min() > 0.0


def test_a_combination_depends_only_on_its_own_objects(tiny):
    _, _, variables, (images, boxes, present, combos), apply = tiny
    logits, _ = apply(variables, images, boxes, present, combos)
    moved = boxes.at[:, 3].set(jnp.asarray([1.0, 2.0, 30.0, 31.0]))
    logits2, _ = apply(variables, images, moved, present, combos)
    uses_3 = np.array([3 in c for c in COMBOS])
    np.testing.assert_allclose(logits2[:, ~uses_3], logits[:, ~uses_3], atol=1e-6)
    assert not np.allclose(logits2[1, uses_3], logits[1, uses_3], atol=1e-4)
    # Whatever an absent object's box holds (NaN here) changes nothing.
    garbage = boxes.at[0, 3].set(jnp.nan)
    logits3, _ = apply(variables, images, garbage, present, combos)
    np.testing.assert_array_equal(np.asarray(logits3), np.asarray(logits))
    # Swapping the arguments of a binary combination changes its logits (slots are ordered).
    np.testing.assert_raises(
        AssertionError, np.testing.assert_allclose, logits[1, 4], logits[1, 5], 1e-4
    )


def test_backbone_runs_once_per_image_not_per_combination(tiny):
    cfg, net, variables, inputs, _ = tiny

    def stem_conv_batches(module: model.PredicateNet) -> list[int]:
        """Batch sizes of every conv whose input is an RGB image (the backbone's conv1)."""
        jaxpr = jax.make_jaxpr(lambda v, *a: module.apply(v, *a))(variables, *inputs)
        found: list[int] = []

        def walk(jp) -> None:
            for eqn in jp.eqns:
                if eqn.primitive.name == "conv_general_dilated":
                    shape = eqn.invars[0].aval.shape
                    if shape[-1] == 3:
                        found.append(shape[0])
                for param in eqn.params.values():
                    for sub in param if isinstance(param, tuple | list) else (param,):
                        if isinstance(sub, jax.extend.core.ClosedJaxpr):
                            walk(sub.jaxpr)
                        elif isinstance(sub, jax.extend.core.Jaxpr):
                            walk(sub)

        walk(jaxpr.jaxpr)
        return found

    assert stem_conv_batches(net) == [B]
    paper = model.build_model(cfg, num_predicates=P, paper_dataflow=True)
    assert stem_conv_batches(paper) == [B * len(COMBOS)]


def test_paper_dataflow_variant_computes_the_same_function(tiny):
    cfg, _, variables, inputs, apply = tiny
    paper = model.build_model(cfg, num_predicates=P, paper_dataflow=True)
    ours, valid = apply(variables, *inputs)
    theirs, valid2 = jax.jit(paper.apply)(variables, *inputs)
    np.testing.assert_array_equal(np.asarray(valid), np.asarray(valid2))
    np.testing.assert_allclose(np.asarray(theirs), np.asarray(ours), rtol=1e-4, atol=1e-5)


def test_frozen_backbone_gets_zero_gradients_and_keeps_its_statistics(tiny):
    cfg, net, variables, inputs, _ = tiny
    assert cfg.backbone.frozen

    @jax.jit
    def step(params, batch_stats):
        def loss(p):
            (logits, valid), updates = net.apply(
                {"params": p, "batch_stats": batch_stats},
                *inputs,
                train=True,
                mutable=["batch_stats"],
            )
            return jnp.sum(jax.nn.softplus(logits) * valid[..., None]), updates

        return jax.grad(loss, has_aux=True)(params)

    grads, updates = step(variables["params"], variables["batch_stats"])
    bb = jax.tree_util.tree_leaves(grads["backbone"])
    assert bb and all(float(jnp.abs(g).max()) == 0.0 for g in bb)
    head = jax.tree_util.tree_leaves(grads["head"]) + jax.tree_util.tree_leaves(grads["classifier"])
    assert sum(float(jnp.abs(g).sum()) for g in head) > 0.0
    for old, new in zip(
        jax.tree_util.tree_leaves(variables["batch_stats"]["backbone"]),
        jax.tree_util.tree_leaves(updates["batch_stats"]["backbone"]),
        strict=True,
    ):
        np.testing.assert_array_equal(np.asarray(old), np.asarray(new))
    # The head's BatchNorm statistics do move in train mode.
    changed = [
        not np.array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(
            jax.tree_util.tree_leaves(variables["batch_stats"]["head"]),
            jax.tree_util.tree_leaves(updates["batch_stats"]["head"]),
            strict=True,
        )
    ]
    assert all(changed)
    mask = model.trainable_mask(variables["params"], cfg)
    assert not any(jax.tree_util.tree_leaves(mask["backbone"]))
    assert all(jax.tree_util.tree_leaves(mask["head"]))


def test_box_coverage_marks_where_the_argument_lies_in_the_union():
    union = jnp.asarray([[0.0, 0.0, 70.0, 70.0]])
    args = jnp.asarray([[[0.0, 0.0, 70.0, 70.0], [0.0, 0.0, 35.0, 70.0], [10.0, 10.0, 15.0, 20.0]]])
    cov = np.asarray(model.box_coverage(union, args, 7))[0]  # [3, 7, 7]
    np.testing.assert_allclose(cov[0], 1.0)
    np.testing.assert_allclose(cov[1][:, :3], 1.0)
    np.testing.assert_allclose(cov[1][:, 3], 0.5)
    np.testing.assert_allclose(cov[1][:, 4:], 0.0)
    np.testing.assert_allclose(cov[2].sum() * 100.0, 5.0 * 10.0, rtol=1e-5)  # area preserved
    assert cov[2][1, 1] == pytest.approx(0.5) and cov[2][0].sum() == 0.0


def test_union_box_spans_the_present_arguments():
    boxes = jnp.asarray([[[0.0, 5.0, 10.0, 10.0], [20.0, 0.0, 30.0, 8.0], [1.0, 1.0, 2.0, 2.0]]])
    present = jnp.asarray([[True, True, False]])
    combos = jnp.asarray([[0, 1], [1, -1], [0, 2]], jnp.int32)
    _, arg_mask, union, valid = model.combination_boxes(boxes, present, combos)
    np.testing.assert_allclose(np.asarray(union[0, 0]), [0.0, 0.0, 30.0, 10.0])
    np.testing.assert_allclose(np.asarray(union[0, 1]), [20.0, 0.0, 30.0, 8.0])
    np.testing.assert_array_equal(np.asarray(valid), [[True, True, False]])
    np.testing.assert_array_equal(np.asarray(arg_mask[0, 1]), [True, False])


def test_presets_follow_the_paper_and_reject_unknown_names():
    paper = model.model_config("paper")
    assert paper.backbone.arch == "resnet50" and paper.backbone.num_stages == 3
    assert paper.backbone.frozen and paper.head_width == 2048 and paper.box_channels == 256
    assert model.stage_channels(paper.backbone.arch, paper.backbone.width, 3) == 1024
    assert model.model_config("cpu").backbone.arch == "resnet18"
    with pytest.raises(ValueError, match="unknown model preset 'huge'"):
        model.model_config("huge")


def test_normalize_images_uses_imagenet_statistics():
    x = np.array([[[0, 255, 124]]], np.uint8)
    got = np.asarray(model.normalize_images(x))
    want = (x / 255.0 - np.array(model.IMAGENET_MEAN)) / np.array(model.IMAGENET_STD)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, want, rtol=1e-6)


def test_config_survives_a_json_round_trip():
    """Checkpoint metadata stores the config as JSON; the model must rebuild from it alone."""
    import json

    import ml_collections

    for preset in model.predicate_net.PRESETS:
        cfg = model.model_config(preset)
        back = ml_collections.ConfigDict(json.loads(cfg.to_json()))
        assert model.build_model(back, P) == model.build_model(cfg, P)


def test_bad_inputs_are_named(tiny):
    _, net, variables, (images, boxes, present, combos), _ = tiny
    with pytest.raises(ValueError, match=r"combos\[1, 0\] = 4 is not an object index in 0\.\.3"):
        net.apply(variables, images, boxes, present, jnp.asarray([[0, -1], [4, -1]], jnp.int32))
    with pytest.raises(ValueError, match=r"boxes \[B, O, 4\] and present \[B, O\]"):
        net.apply(variables, images, boxes[:, :, :3], present, combos)
    with pytest.raises(ValueError, match=r"images must be \[B, H, W, 3\]"):
        net.apply(variables, images[..., :1], boxes, present, combos)
