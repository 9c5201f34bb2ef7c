"""Shared generated fixtures of the training tests: a tiny PDDL domain and random batches.

Imported by test_train*.py, test_checkpoint*.py and test_infer*.py. Every test uses the
same tiny config and shapes so that the compiled steps are shared within a pytest run.
"""

from __future__ import annotations

import functools

import ml_collections
import numpy as np

from configs import base as base_config
from gp_jax.pddl import Pddl
from gp_jax.pddl.combos import Layout

TINY_DOMAIN = """
(define (domain tiny)
  (:requirements :strips :typing :negative-preconditions :equality)
  (:types thing)
  (:constants hand)
  (:predicates (closed ?x - thing) (in ?x - thing ?y - object) (visible ?x - object))
  (:action put-into
    :parameters (?x - thing ?y - thing)
    :precondition (and (not (= ?x ?y)) (in ?x hand) (not (closed ?y)))
    :effect (and (in ?x ?y) (not (in ?x hand))))
  (:action close
    :parameters (?x - thing)
    :precondition (not (closed ?x))
    :effect (closed ?x)))
"""
TINY_PROBLEM = "(define (problem tiny-p) (:domain tiny) (:objects a b - thing))"

B, H, W = 2, 32, 32


@functools.lru_cache(maxsize=1)
def tiny_pddl() -> Pddl:
    return Pddl.from_text(TINY_DOMAIN, TINY_PROBLEM, distinct_arguments=True)


@functools.lru_cache(maxsize=1)
def tiny_layout() -> Layout:
    p = tiny_pddl()
    return Layout.from_pddl(p)


def tiny_config(**overrides) -> ml_collections.ConfigDict:
    """The tiny model, quiet, a learning rate that moves the head within a few steps."""
    config = base_config.get_config("tiny")
    config.learning_rate = 3e-3
    config.log_every_steps = 1
    config.progress = False
    config.num_epochs = 2
    for k, v in overrides.items():
        config[k] = v
    return config


def make_batch(rng: np.random.Generator, batch_size: int = B) -> dict[str, np.ndarray]:
    """A random batch of the pipeline's layout with labels of real ground actions."""
    p = tiny_pddl()
    o, n = len(p.objects), p.num_propositions
    calls = p.action_calls()
    images = rng.integers(0, 256, (batch_size, 2, H, W, 3), dtype=np.uint8)
    xy = rng.uniform(0, W / 2, (batch_size, 2, o, 2))
    wh = rng.uniform(4, W / 2, (batch_size, 2, o, 2))
    boxes = np.concatenate([xy, xy + wh], axis=-1).astype(np.float32)
    present = rng.random((batch_size, 2, o)) < 0.8
    labels = np.stack([p.partial_states(calls[i]) for i in rng.integers(0, len(calls), batch_size)])
    state = rng.random((batch_size, 2, n)) < 0.3
    return {
        "images": images,
        "boxes": boxes,
        "present": present,
        "labels": labels.astype(bool),
        "state": state,
        "mask": np.ones((batch_size,), np.float32),
    }


def make_source(num_batches: int, seen_epochs: list[int | None] | None = None):
    """A BatchSource: ``source(epoch)`` yields ``num_batches`` batches drawn for that epoch
    (None: a fixed view)."""

    def source(epoch: int | None):
        if seen_epochs is not None:
            seen_epochs.append(epoch)
        rng = np.random.default_rng((7, 0 if epoch is None else epoch + 1))
        return [make_batch(rng) for _ in range(num_batches)]

    return source


# How a checkpoint step gets damaged (a full disk, a copy cut short, a half-deleted folder):
# {how: (what under DIR/<step> is damaged, what the warning then says)}
DAMAGE = {
    "a truncated state file": ("state", "bytes, "),
    "no metadata file": ("metadata/metadata", "metadata/metadata is missing"),
    "no state folder": ("state", "its state/ folder is missing"),
    "no tree structure": ("state/_METADATA", "state/_METADATA is missing"),
    "garbled metadata": ("metadata/metadata", "metadata/metadata is unreadable or not JSON"),
}


def damage_step(step_dir, how: str) -> None:
    """Damages the checkpoint step folder ``step_dir`` (``DIR/<step>``) as ``how`` says."""
    import shutil
    from pathlib import Path

    target = Path(step_dir) / DAMAGE[how][0]
    if how == "a truncated state file":
        biggest = max(target.glob("**/d/*"), key=lambda p: p.stat().st_size)
        with open(biggest, "r+b") as f:
            f.truncate(biggest.stat().st_size // 2)
    elif how == "garbled metadata":
        target.write_text('{"epoch": 2')
    elif target.is_dir():
        shutil.rmtree(target)
    else:
        target.unlink()


def test_tiny_layout_follows_the_combination_order():
    layout = tiny_layout()
    assert layout.objects == ("hand", "a", "b")
    assert layout.num_combinations == 3 + 6  # singles, then ordered pairs of distinct objects
    for n, prop in enumerate(layout.propositions):
        pred = layout.predicates[layout.prop_predicate[n]]
        args = [layout.objects[i] for i in layout.table[layout.prop_combination[n]] if i >= 0]
        assert prop == pred + "(" + ", ".join(args) + ")"
    assert Layout.from_json(layout.to_json()).to_json() == layout.to_json()


def network_on(predictor, image: np.ndarray, boxes: np.ndarray, present: np.ndarray) -> np.ndarray:
    """Probabilities [N] of ``predictor``'s network run straight on one prepared frame
    (uint8 [H, W, 3], boxes [O, 4], present [O]): no resizing, the checkpoint's temperatures;
    NaN where invalid."""
    import jax

    from gp_jax import model

    # jitted: op by op, every op of the network compiles apart (seconds per test)
    run = jax.jit(
        lambda v, i, b, p: model.proposition_logits(predictor.net, v, i, b, p, predictor.layout)
    )
    logits, valid, _ = run(predictor.variables, image[None], boxes[None], present[None])
    probs = np.asarray(jax.nn.sigmoid(logits * predictor.inverse_temperature() + predictor.bias()))[
        0
    ]
    return np.where(np.asarray(valid)[0], probs, np.nan)
