"""Gridworld records: sampled action instances rendered and written in the gp_jax schema.

Each example is one ground action: one pre and one post frame (K = 1), a box for
every object in `Pddl` order (all present), the action's partial-state labels
`[2, 2, N]` and the full `state [2, N]` (pre, post). Splits:

* ``train``: the training actions (Oracle, DNF CE, DNF WCE);
* ``train_extra``: as many further actions, so that Half DNF can keep only the
  pre image of each ``train`` action and only the post image of each
  ``train_extra`` action (twice the actions, the same number of images);
* ``test``: evaluated against the full states;
* ``val``: sampled like ``test``, on its own stream: what each model's calibration is
  fitted on (extra data: the other splits do not change with it). :func:`add_splits`
  adds it to records generated without it.

Every split has its own random stream, derived from the seed, so a split's
content does not depend on the size of the others.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from gp_jax.data import records
from gp_jax.data.images import encode_jpeg
from gp_jax.envs.gridworld import DOMAIN_PATH, PROBLEM_PATH, load_pddl
from gp_jax.envs.gridworld.render import render
from gp_jax.envs.gridworld.sampler import Sample, StateSampler
from gp_jax.pddl import Pddl

IMAGE_SIZE = 64  # the experiment's frame size (gp_jax.envs.gridworld.experiment)
JPEG_QUALITY = 95
DESCRIPTION = "gp_jax Gridworld: sampled actions"


def split_rng(seed: int, split: str) -> np.random.Generator:
    """The random stream of one split (independent of the other splits)."""
    return np.random.default_rng([int(seed), zlib.crc32(split.encode())])


def to_example(
    pddl: Pddl,
    sample: Sample,
    example_id: str,
    calls: list[str],
    size: int = IMAGE_SIZE,
    quality: int = JPEG_QUALITY,
) -> dict[str, Any]:
    """One record dict (schema of `gp_jax.data.records`) of a sampled action."""
    o = len(pddl.objects)
    out: dict[str, Any] = {
        "id": example_id,
        "action": sample.call,
        "action_id": np.int32(calls.index(sample.call)),
        "objects": list(pddl.objects),
        "labels": pddl.partial_states(sample.call),
        "state": np.stack([sample.pre, sample.post]),
    }
    for phase, state in (("pre", sample.pre), ("post", sample.post)):
        true = [pddl.propositions[i] for i in np.flatnonzero(state)]
        image, boxes = render(true, size=size, objects=pddl.objects)
        out[f"{phase}_frames"] = [encode_jpeg(image, quality=quality)]
        out[f"{phase}_boxes"] = boxes[None]
        out[f"{phase}_present"] = np.ones((1, o), dtype=bool)
    return out


def examples(
    pddl: Pddl,
    sampler: StateSampler,
    split: str,
    n: int,
    rng: np.random.Generator,
    size: int = IMAGE_SIZE,
    progress: Any = None,
) -> Iterator[dict[str, Any]]:
    """Yields n record dicts of one split; `progress` (a tqdm bar) is advanced per example."""
    calls = sampler.calls
    for i, smp in enumerate(sampler.samples(n, rng)):
        yield to_example(pddl, smp, f"{split}-{i:06d}", calls, size=size)
        if progress is not None:
            progress.update(1)


def domain_hash() -> str:
    """The hash of Gridworld's domain and problem text, which its records carry."""
    return records.domain_hash(
        *(p.read_text(encoding="utf-8") for p in (DOMAIN_PATH, PROBLEM_PATH))
    )


def metadata(pddl: Pddl, sampler: StateSampler, size: int, seed: int) -> dict[str, Any]:
    """What `records.finalize` stores beside the shards."""
    return {
        "env": "gridworld",
        "propositions": list(pddl.propositions),
        "distinct_arguments": pddl.distinct_arguments,
        "objects": list(pddl.objects),
        "predicates": list(pddl.predicates),
        "static": pddl.static.tolist(),
        "changeable": sampler.changeable.tolist(),
        "actions": list(sampler.calls),
        "domain_hash": domain_hash(),
        "label_rule": pddl.label_rule,
        "image_size": int(size),
        "seed": int(seed),
        "p_true": sampler.p_true,
        "sampler": sampler.counts.as_dict(),
    }


def build(
    out_dir: str | os.PathLike,
    sizes: Mapping[str, int],
    seed: int = 0,
    size: int = IMAGE_SIZE,
    examples_per_shard: int = 2048,
    progress: bool = True,
) -> dict[str, Any]:
    """Samples, renders and writes every split of `sizes`, then finalizes `out_dir`.

    Returns the metadata written (including the sampler's rejection counts).
    """
    from tqdm import tqdm

    pddl = load_pddl()
    sampler = StateSampler(pddl)
    feats = records.features(pddl.num_propositions, len(pddl.objects), with_state=True)
    stamp = domain_hash()
    for split, n in sizes.items():
        if n <= 0:
            continue
        with tqdm(total=n, desc=f"gridworld {split}", disable=not progress, unit="ex") as bar:
            gen = examples(pddl, sampler, split, n, split_rng(seed, split), size, bar)
            records.write_split(out_dir, split, gen, feats, examples_per_shard, domain_hash=stamp)
    meta = metadata(pddl, sampler, size, seed)
    records.finalize(out_dir, feats, meta, description=DESCRIPTION)
    return records.read_metadata(out_dir)


def add_splits(
    out_dir: str | os.PathLike,
    sizes: Mapping[str, int],
    examples_per_shard: int = 2048,
    progress: bool = True,
) -> dict[str, Any]:
    """Samples and writes the splits of `sizes` into finalized records at `out_dir` (with the
    seed and image size they were made with; a split there already is replaced), then
    finalizes them again. The other splits are left as they are: every split has its own
    random stream.

    Returns the metadata written (the sampler's counts add those of the new splits).

    Raises:
      records.RecordError: `out_dir` holds no finalized Gridworld records of this domain.
    """
    from tqdm import tqdm

    old = records.read_metadata(out_dir)
    if old.get("env") != "gridworld" or old.get("domain_hash") != domain_hash():
        raise records.RecordError(f"{out_dir}: not Gridworld records of this domain")
    pddl = load_pddl()
    sampler = StateSampler(pddl)
    feats = records.features(pddl.num_propositions, len(pddl.objects), with_state=True)
    seed, size, stamp = int(old["seed"]), int(old["image_size"]), str(old["domain_hash"])
    for split, n in sizes.items():
        with tqdm(total=n, desc=f"gridworld {split}", disable=not progress, unit="ex") as bar:
            gen = examples(pddl, sampler, split, n, split_rng(seed, split), size, bar)
            records.write_split(out_dir, split, gen, feats, examples_per_shard, domain_hash=stamp)
    meta = metadata(pddl, sampler, size, seed)
    before, added = old.get("sampler") or {}, meta["sampler"]
    if before:  # the counts of every split generated
        calls = dict(before.get("rejected_calls", {}))
        for k, v in added["rejected_calls"].items():
            calls[k] = calls.get(k, 0) + v
        emitted = before["emitted"] + added["emitted"]
        flips = before["mean_repair_flips"] * before["emitted"]
        flips += added["mean_repair_flips"] * added["emitted"]
        meta["sampler"] = {
            "emitted": emitted,
            "rejected": before["rejected"] + added["rejected"],
            "rejected_calls": dict(sorted(calls.items())),
            "mean_repair_flips": flips / max(1, emitted),
        }
    records.finalize(out_dir, feats, meta, description=DESCRIPTION)
    return records.read_metadata(out_dir)
