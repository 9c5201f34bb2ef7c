"""Flax ResNet stages: shapes of the stride-16 cut, trainable vs frozen behaviour."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gp_jax.model.resnet import ResNet

X = jnp.asarray(np.random.default_rng(0).normal(size=(2, 40, 56, 3)), jnp.float32)


@pytest.mark.parametrize("arch,expansion", [("resnet18", 1), ("resnet50", 4)])
def test_stage_features_have_torchvision_strides_and_channels(arch, expansion):
    net = ResNet(arch=arch, width=2, num_stages=3, blocks=(1, 1, 1))
    shapes = jax.eval_shape(lambda: net.init_with_output(jax.random.key(0), X)[0])
    assert shapes["stem"].shape == (2, 10, 14, 2)
    assert shapes["layer1"].shape == (2, 10, 14, 2 * expansion)
    assert shapes["layer2"].shape == (2, 5, 7, 4 * expansion)
    assert shapes["layer3"].shape == (2, 3, 4, 8 * expansion)
    assert "layer4" not in shapes


def _grads_and_stats(frozen: bool):
    net = ResNet(arch="resnet18", width=2, num_stages=3, blocks=(1, 1, 1), frozen=frozen)
    variables = jax.jit(net.init)(jax.random.key(0, impl="rbg"), X)

    @jax.jit
    def step(params, stats):
        def loss(p):
            out, upd = net.apply(
                {"params": p, "batch_stats": stats}, X, train=True, mutable=["batch_stats"]
            )
            return jnp.sum(out["layer3"] ** 2), upd["batch_stats"]

        return jax.grad(loss, has_aux=True)(params)

    grads, new_stats = step(variables["params"], variables["batch_stats"])
    grad_norm = sum(float(jnp.abs(g).sum()) for g in jax.tree_util.tree_leaves(grads))
    moved = [
        not np.array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(
            jax.tree_util.tree_leaves(variables["batch_stats"]),
            jax.tree_util.tree_leaves(new_stats),
            strict=True,
        )
    ]
    return grad_norm, moved


def test_trainable_backbone_learns_and_updates_batch_statistics():
    grad_norm, moved = _grads_and_stats(frozen=False)
    assert grad_norm > 0.0 and all(moved)


def test_frozen_backbone_stops_gradients_and_keeps_running_statistics():
    grad_norm, moved = _grads_and_stats(frozen=True)
    assert grad_norm == 0.0 and not any(moved)
