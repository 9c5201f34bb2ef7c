"""Records (atomic ArrayRecord shards, tfds metadata) and the grain batch pipeline."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gp_jax.data import images, pipeline, records

N, O = 7, 3  # noqa: E741  (axis names of STYLE.md)
HASH = records.domain_hash("a test domain")  # what every record of these folders carries


def _example(i: int, rng: np.random.Generator, with_state: bool = False) -> dict:
    kpre, kpost = 1 + i % 3, 1 + (i + 1) % 2
    h, w = (24, 40) if i % 2 else (20, 28)

    def frames(k: int, value: int) -> list[bytes]:
        return [images.encode_jpeg(np.full((h, w, 3), value + 10 * j, np.uint8)) for j in range(k)]

    def boxes(k: int) -> np.ndarray:
        b = rng.uniform(0, 10, (k, O, 4)).astype(np.float32)
        b[..., 2:] += b[..., :2]
        return b

    ex = {
        "id": f"v{i}",
        "action": f"act(a{i % 2})",
        "action_id": i % 5,
        "objects": ["hand", "a", "b"],
        "pre_frames": frames(kpre, 40),
        "post_frames": frames(kpost, 160),
        "pre_boxes": boxes(kpre),
        "post_boxes": boxes(kpost),
        "pre_present": rng.random((kpre, O)) < 0.7,
        "post_present": rng.random((kpost, O)) < 0.7,
        "labels": rng.random((2, 2, N)) < 0.3,
    }
    if with_state:
        ex["state"] = rng.random((2, N)) < 0.5
    return ex


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("records")
    rng = np.random.default_rng(0)
    train = [_example(i, rng) for i in range(11)]
    test = [_example(100 + i, rng) for i in range(2)]
    feats = records.features(N, O)
    assert (
        records.write_split(out, "train", train, feats, examples_per_shard=4, domain_hash=HASH)
        == 11
    )
    assert (
        records.write_split(out, "test", test, feats, examples_per_shard=4, domain_hash=HASH) == 2
    )
    meta = {"propositions": [f"p{i}" for i in range(N)], "objects": ["hand", "a", "b"]}
    meta["domain_hash"] = HASH
    counts = records.finalize(out, feats, meta)
    return out, train, test, counts


def test_written_examples_read_back_equal(dataset):
    out, train, test, counts = dataset
    assert counts == {"test": 2, "train": 11}
    src = records.open_split(out, "train")
    assert len(src) == 11
    for ex, got in zip(train, src, strict=True):
        assert got["id"] == ex["id"] and got["action"] == ex["action"]
        assert int(got["action_id"]) == ex["action_id"]
        assert list(got["objects"]) == ex["objects"]
        assert got["pre_frames"] == ex["pre_frames"]  # JPEG bytes, untouched
        assert got["post_frames"] == ex["post_frames"]
        for key in ("pre_boxes", "post_boxes", "pre_present", "post_present", "labels"):
            np.testing.assert_array_equal(got[key], ex[key])


def test_tfds_reader_decodes_frames_to_arrays(dataset):
    out, train, *_ = dataset
    got = records.open_split(out, "train", decode_frames=True)[1]
    assert got["pre_frames"][0].shape == (24, 40, 3)
    assert got["pre_frames"][0].dtype == np.uint8


def test_metadata_round_trips_with_sizes(dataset):
    out, *_ = dataset
    meta = records.read_metadata(out)
    assert meta["propositions"] == [f"p{i}" for i in range(N)]
    assert meta["num_propositions"] == N and meta["num_objects"] == O
    assert meta["split_sizes"] == {"test": 2, "train": 11}


def test_finalize_is_repeatable_after_more_shards(tmp_path):
    rng = np.random.default_rng(1)
    feats = records.features(N, O)
    records.write_shard(tmp_path, "train", 0, [_example(0, rng)], feats, domain_hash=HASH)
    records.write_shard(tmp_path, "train", 1, [], feats, domain_hash=HASH)  # an all-skipped chunk
    records.finalize(tmp_path, feats, {"domain_hash": HASH})
    records.write_shard(
        tmp_path, "train", 2, [_example(1, rng), _example(2, rng)], feats, domain_hash=HASH
    )
    assert records.finalize(tmp_path, feats, {"domain_hash": HASH}) == {"train": 3}
    assert [e["id"] for e in records.open_split(tmp_path, "train")] == ["v0", "v1", "v2"]


def test_interrupted_shard_leaves_no_shard(tmp_path):
    rng = np.random.default_rng(2)
    feats = records.features(N, O)

    def examples():
        yield _example(0, rng)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        records.write_shard(tmp_path, "train", 0, examples(), feats, domain_hash=HASH)
    assert records.list_parts(tmp_path) == {}
    assert not list((tmp_path / records.PARTS_DIR).iterdir())


def test_bad_example_is_named_with_the_problem(tmp_path):
    rng = np.random.default_rng(3)
    feats = records.features(N, O)
    ex = _example(0, rng)
    ex["pre_boxes"] = ex["pre_boxes"][:, :2]
    with pytest.raises(records.RecordError, match=r"'v0'.*pre_boxes.*expected"):
        records.write_shard(tmp_path, "train", 0, [ex], feats, domain_hash=HASH)
    ex = _example(1, rng)
    ex["post_frames"] = [np.zeros((4, 4, 3), np.uint8)]
    with pytest.raises(records.RecordError, match="JPEG bytes"):
        records.write_shard(tmp_path, "train", 0, [ex], feats, domain_hash=HASH)


def test_state_feature_round_trips(tmp_path):
    rng = np.random.default_rng(4)
    feats = records.features(N, O, with_state=True)
    exs = [_example(i, rng, with_state=True) for i in range(3)]
    records.write_split(tmp_path, "train", exs, feats, domain_hash=HASH)
    records.finalize(tmp_path, feats, {"domain_hash": HASH})
    src = records.open_split(tmp_path, "train")
    for ex, got in zip(exs, src, strict=True):
        np.testing.assert_array_equal(got["state"], ex["state"])
    batch = next(iter(pipeline.epoch_batches(src, 0, pipeline.PipelineConfig(batch_size=2))))
    assert batch["state"].shape == (2, 2, N)


CFG = pipeline.PipelineConfig(batch_size=4, height=30, width=48, seed=3)


def test_batches_have_static_shapes_and_padding_mask(dataset):
    out, train, *_ = dataset
    src = records.open_split(out, "train")
    batches = list(pipeline.epoch_batches(src, 0, CFG))
    assert len(batches) == pipeline.num_batches(11, 4) == 3
    spec = pipeline.batch_spec(CFG, O, N, with_state=False)
    for b in batches:
        assert set(b) == set(spec)
        for k, (shape, dtype) in spec.items():
            assert b[k].shape == shape and b[k].dtype == dtype, k
    mask = np.concatenate([b["mask"] for b in batches])
    np.testing.assert_array_equal(mask, [1.0] * 11 + [0.0])
    last = batches[-1]
    assert not last["images"][-1].any() and not last["labels"][-1].any()


def test_epoch_visits_each_example_once_with_its_labels(dataset):
    out, train, *_ = dataset
    src = records.open_split(out, "train")
    by_labels = {ex["labels"].tobytes(): ex for ex in train}
    seen = []
    for b in pipeline.epoch_batches(src, 0, CFG):
        for row in range(CFG.batch_size):
            if b["mask"][row]:
                ex = by_labels[b["labels"][row].tobytes()]
                seen.append(ex["id"])
                # present agrees with one of the example's keyframes; absent boxes are zero
                pre_p = b["present"][row, 0]
                assert any((pre_p == p).all() for p in ex["pre_present"])
                assert not b["boxes"][row, 0][~pre_p].any()
    assert sorted(seen) == sorted(ex["id"] for ex in train)


def test_shuffle_and_keyframes_are_seeded_per_epoch(dataset):
    out, *_ = dataset
    src = records.open_split(out, "train")

    def order(epoch: int, cfg=CFG) -> list[bytes]:
        return [
            b["labels"][r].tobytes() + b["images"][r, :, 0, 0, 0].tobytes()
            for b in pipeline.epoch_batches(src, epoch, cfg)
            for r in range(cfg.batch_size)
            if b["mask"][r]
        ]

    assert order(0) == order(0)
    assert order(0) != order(1)
    unshuffled = pipeline.PipelineConfig(batch_size=4, height=30, width=48, shuffle=False)
    labels = [o[: 2 * 2 * N] for o in order(0, unshuffled)]
    assert labels == [records.open_split(out, "train")[i]["labels"].tobytes() for i in range(11)]


def test_keyframe_draw_covers_all_pre_frames(dataset):
    out, train, *_ = dataset
    src = records.open_split(out, "train")
    ex = src[2]  # 3 pre keyframes, distinct grey levels 40, 50, 60
    assert len(ex["pre_frames"]) == 3
    cfg = pipeline.PipelineConfig(batch_size=1, height=30, width=48)
    levels = set()
    for epoch in range(20):
        row = pipeline.sample_example(ex, np.random.default_rng((0, epoch, 2)), cfg, False)
        levels.add(round(float(row["images"][0, 0, 0, 0]), -1))
    assert levels == {40.0, 50.0, 60.0}


def test_resize_to_target_height_scales_boxes():
    img = np.zeros((20, 40, 3), np.uint8)
    img[5:10, 10:20] = 255
    boxes = np.array([[10, 5, 20, 10]], np.float32)
    out, b = images.resize_and_pad(img, boxes, height=40, width=100, target_height=40)
    assert out.shape == (40, 100, 3)
    np.testing.assert_allclose(b, [[20, 10, 40, 20]])
    assert out[12:18, 22:38].min() > 200 and out[:, 80:].max() == 0
    # too wide for the pad width: shrunk further, nothing cropped
    out, b = images.resize_and_pad(img, boxes, height=40, width=60, target_height=40)
    np.testing.assert_allclose(b, [[15, 7.5, 30, 15]])


def test_worker_processes_give_the_same_epoch(dataset):
    out, *_ = dataset
    src = records.open_split(out, "train")
    cfg = pipeline.PipelineConfig(batch_size=4, height=30, width=48, seed=3, num_workers=2)
    with_workers = list(pipeline.epoch_batches(src, 1, cfg))
    in_process = list(pipeline.epoch_batches(src, 1, CFG))
    assert len(with_workers) == len(in_process)
    for a, b in zip(with_workers, in_process, strict=True):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])


def test_empty_split_reads_as_empty(tmp_path):
    rng = np.random.default_rng(5)
    feats = records.features(N, O)
    records.write_split(tmp_path, "train", [_example(0, rng)], feats, domain_hash=HASH)
    records.write_split(tmp_path, "test", [], feats, domain_hash=HASH)
    assert records.finalize(tmp_path, feats, {"domain_hash": HASH}) == {"test": 0, "train": 1}
    assert len(records.open_split(tmp_path, "test")) == 0
    with pytest.raises(records.RecordError, match="no split 'val'"):
        records.open_split(tmp_path, "val")


def _fixed_view(src, eval_frames: str, batch_size: int = 4, num_workers: int = 0) -> list:
    """The rows (real ones only) of the fixed view (epoch None) of ``src``."""
    cfg = pipeline.PipelineConfig(
        batch_size=batch_size, height=30, width=48, seed=3, shuffle=False,
        num_workers=num_workers, eval_frames=eval_frames,
    )  # fmt: skip
    return [
        {k: b[k][r] for k in b}
        for b in pipeline.epoch_batches(src, None, cfg)
        for r in range(batch_size)
        if b["mask"][r]
    ]


def _level(image: np.ndarray) -> float:
    return round(float(image[0, 0, 0]), -1)  # the frame's grey level (JPEG: about)


def test_first_eval_frames_are_index_0_of_each_phase(dataset):
    out, *_ = dataset
    src = records.open_split(out, "train")
    rows = _fixed_view(src, "first")
    assert len(rows) == len(src)
    cfg = pipeline.PipelineConfig(height=30, width=48)
    for i, row in enumerate(rows):
        for p, phase in enumerate(("pre", "post")):
            image, boxes, _ = pipeline.phase_view(src[i], phase, 0, cfg)
            np.testing.assert_array_equal(row["images"][p], image)
            np.testing.assert_array_equal(row["boxes"][p], boxes)
        assert (_level(row["images"][0]), _level(row["images"][1])) == (40.0, 160.0)
    # the seeded draw takes later frames of some records, so "first" is a real choice
    drawn = _fixed_view(src, "random")
    assert any(_level(r["images"][0]) != 40.0 for r in drawn)


def test_all_eval_frames_pair_pre_k_with_post_k(dataset):
    out, *_ = dataset
    src = records.open_split(out, "train")
    rows = _fixed_view(src, "all")
    want = [
        (src[i]["id"], k)
        for i in range(len(src))
        for k in range(min(len(src[i]["pre_frames"]), len(src[i]["post_frames"])))
    ]
    assert len(rows) == len(want) > len(src)
    by_labels = {src[i]["labels"].tobytes(): src[i]["id"] for i in range(len(src))}
    got = [(by_labels[r["labels"].tobytes()], int(_level(r["images"][0]) - 40) // 10) for r in rows]
    assert got == want
    for r, (_, k) in zip(rows, want, strict=True):
        assert _level(r["images"][1]) == 160.0 + 10 * k


def _eval_counts(rows: list) -> dict:
    """Confusion counts of a fixed, image-dependent scorer, as evaluation sums them."""
    from gp_jax import metrics

    images = np.stack([r["images"] for r in rows]).astype(np.float32)
    logits = (images.mean(axis=(2, 3, 4))[..., None] + 7.0 * np.arange(N)) % 40 - 20  # [E,2,N]
    labels = np.stack([r["labels"] for r in rows])
    counts = metrics.counts_from_labels(logits, labels, np.arange(N) % 3, 3)
    return {k: np.asarray(v).tolist() for k, v in counts.items()}


@pytest.mark.parametrize("eval_frames", pipeline.EVAL_FRAMES)
def test_eval_metrics_do_not_depend_on_batch_size_or_workers(dataset, eval_frames):
    out, *_ = dataset
    src = records.open_split(out, "train")
    ref = _eval_counts(_fixed_view(src, eval_frames, batch_size=4))
    assert _eval_counts(_fixed_view(src, eval_frames, batch_size=2)) == ref
    assert _eval_counts(_fixed_view(src, eval_frames, batch_size=3, num_workers=1)) == ref


def test_unknown_eval_frames_are_refused():
    with pytest.raises(ValueError, match="eval_frames: expected one of"):
        pipeline.PipelineConfig(eval_frames="middle")


def test_skewed_weights_are_the_original_cosine_draw():
    """Peaks a third of the way into the pre window and two thirds (its mirror) into the post
    window; checked against the original code's form of the weights."""
    for n in (1, 2, 6, 9):
        x = np.arange(n)
        original = np.cos((x - n / 3) * (np.pi / 2) / (n * (1 - 1 / 3)))
        np.testing.assert_allclose(pipeline.skewed_weights(n), original / original.sum())
        np.testing.assert_allclose(
            pipeline.skewed_weights(n, reverse=True), original[::-1] / original.sum()
        )
        assert np.all(pipeline.skewed_weights(n) > 0)  # every frame stays possible
    assert int(np.argmax(pipeline.skewed_weights(9))) == 3  # 9 / 3
    assert int(np.argmax(pipeline.skewed_weights(9, reverse=True))) == 5  # 9 - 1 - 9 / 3


def test_skewed_draw_follows_its_weights_and_is_seeded():
    def draws(seed: int, mode: str) -> np.ndarray:
        rng = np.random.default_rng(seed)
        return np.array([pipeline.draw_keyframes(rng, 9, 6, mode) for _ in range(4000)])

    skewed = draws(0, "skewed")
    np.testing.assert_array_equal(skewed, draws(0, "skewed"))
    for column, n, reverse in ((0, 9, False), (1, 6, True)):
        freq = np.bincount(skewed[:, column], minlength=n) / len(skewed)
        want = pipeline.skewed_weights(n, reverse=reverse)
        np.testing.assert_allclose(freq, want, atol=0.025)
    # skewed: early in the pre window, late in the post window (mean positions)
    assert skewed[:, 0].mean() < (9 - 1) / 2 and skewed[:, 1].mean() > (6 - 1) / 2
    uniform = np.bincount(draws(0, "uniform")[:, 0], minlength=9) / 4000
    np.testing.assert_allclose(uniform, np.full(9, 1 / 9), atol=0.025)
    with pytest.raises(ValueError, match="train_frames: expected one of"):
        pipeline.PipelineConfig(train_frames="cosine")


def test_training_epochs_draw_their_frames_as_train_frames_says(dataset):
    """Through the pipeline: each row of an epoch shows the keyframes `draw_keyframes` gives
    for (epoch key, record) under ``train_frames`` (workers load rows with the same seeds:
    `test_worker_processes_give_the_same_epoch`)."""
    out, *_ = dataset
    src = records.open_split(out, "train")
    by_labels = {src[i]["labels"].tobytes(): i for i in range(len(src))}
    shown = {}
    for mode in pipeline.TRAIN_FRAMES:
        cfg = pipeline.PipelineConfig(batch_size=4, height=30, width=48, train_frames=mode)
        shown[mode] = []
        for epoch in range(3):
            key = pipeline.epoch_key(cfg.seed, epoch)
            for b in pipeline.epoch_batches(src, epoch, cfg):
                for r in np.flatnonzero(b["mask"]):
                    i = by_labels[b["labels"][r].tobytes()]
                    ex = src[i]
                    kpre, kpost = pipeline.draw_keyframes(
                        np.random.default_rng((key, 0, i)),
                        len(ex["pre_frames"]),
                        len(ex["post_frames"]),
                        mode,
                    )
                    got = (_level(b["images"][r, 0]), _level(b["images"][r, 1]))
                    assert got == (40.0 + 10 * kpre, 160.0 + 10 * kpost), (mode, epoch, i)
                    shown[mode].append(got)
    assert shown["skewed"] != shown["uniform"]  # the option changes the frames seen


@pytest.mark.parametrize("epoch", [0, None])
def test_process_shards_together_are_the_unsharded_epoch_batch_by_batch(dataset, epoch):
    """11 examples, batches of 4 over 2 shards (processes): each shard yields the same number
    of batches of 2 rows, and the rows of batch i of both shards are the rows of unsharded
    batch i (the same examples with the same keyframes, padding included)."""
    out, *_ = dataset
    src = records.open_split(out, "train")
    whole = list(pipeline.epoch_batches(src, epoch, CFG))
    shards = [
        list(pipeline.epoch_batches(src, epoch, replace(CFG, shard_index=s, shard_count=2)))
        for s in range(2)
    ]
    assert [len(s) for s in shards] == [len(whole), len(whole)] == [3, 3]

    def rows(batch: dict) -> list[bytes]:
        return sorted(
            b"".join(np.ascontiguousarray(batch[k][r]).tobytes() for k in sorted(batch))
            for r in range(len(batch["mask"]))
        )

    for i, b in enumerate(whole):
        assert all(s[i]["images"].shape[0] == 2 for s in shards)
        assert rows(b) == sorted(rows(shards[0][i]) + rows(shards[1][i]))
    assert sum(float(s[-1]["mask"].sum()) for s in shards) == 3.0  # 11 = 4 + 4 + 3


def test_shards_must_split_the_batch():
    with pytest.raises(ValueError, match="batch_size 5 does not split into 2 shards"):
        pipeline.PipelineConfig(batch_size=5, shard_count=2)
    with pytest.raises(ValueError, match="shard_index 2 is not in 0..1"):
        pipeline.PipelineConfig(batch_size=4, shard_index=2, shard_count=2)


_WRITE_SHARD = """
import sys
import numpy as np
from test_data_records import _example, HASH, N, O
from gp_jax.data import records
rng = np.random.default_rng(0)
feats = records.features(num_propositions=N, num_objects=O)
records.write_shard(sys.argv[1], "train", 0, [_example(i, rng) for i in range(3)], feats, domain_hash=HASH)
"""


def test_a_shard_has_the_same_bytes_in_every_process(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    from array_record.python import array_record_module

    tests = str(Path(__file__).parent)
    shards = []
    for seed in ("1", "2"):  # the proto map's order followed the process's hash seed
        env = {**os.environ, "PYTHONHASHSEED": seed}
        env["PYTHONPATH"] = os.pathsep.join([tests, env.get("PYTHONPATH", "")])
        out = tmp_path / seed
        subprocess.run([sys.executable, "-c", _WRITE_SHARD, str(out)], env=env, check=True)
        shards.append(records.part_path(out, "train", 0).read_bytes())
    assert shards[0] == shards[1]
    # the same records as tfds's own serialisation, only in a fixed order
    rng = np.random.default_rng(0)
    feats = records.features(num_propositions=N, num_objects=O)
    reader = array_record_module.ArrayRecordReader(
        str(records.part_path(tmp_path / "1", "train", 0))
    )
    got = reader.read_all()
    reader.close()
    from tensorflow_datasets.core import example_serializer

    proto = example_serializer.ExampleSerializer(feats.get_serialized_info())
    for i, raw in enumerate(got):
        # as the writer checks and completes it (source frame indices -1 when not given)
        ex = records._check_example(_example(i, rng), N, O, False, HASH)
        want = proto.get_tf_example(feats.encode_example(ex))
        assert type(want).FromString(raw) == want


# ---------------------------------------------------------------------------------------
# Folders of mixed domains, broken metadata, the earlier format

OTHER = records.domain_hash("another domain")


def _copy(dataset, dst):
    """A copy of the module's records folder, finalized again (its tfds names hard links
    of its parts, as a build leaves them; copytree copies each link as a file)."""
    import shutil

    out = dataset[0]
    shutil.copytree(out, dst)
    meta = records.read_metadata(dst)
    records.finalize(dst, records.features(N, O), meta)
    return dst


def _swap_in(part, examples, feats, domain_hash: str, scratch) -> None:
    """Overwrites shard file `part` in place (as `cp` would, so its hard links see it) with
    a shard of `examples` written under `feats` and `domain_hash`."""
    import shutil

    exs = [{k: v for k, v in e.items() if k != records.DOMAIN_HASH_KEY} for e in examples]
    records.write_shard(scratch, "train", 0, exs, feats, domain_hash=domain_hash)
    shutil.copyfile(records.part_path(scratch, "train", 0), part)


def _check_records(out, capsys) -> tuple[int, list[str]]:
    from data_prep import check_records

    rc = check_records.main([str(out)])
    return rc, [x for x in capsys.readouterr().out.splitlines() if x.startswith("broken: ")]


def test_a_shard_of_another_domain_is_refused_naming_it_and_both_hashes(dataset, tmp_path, capsys):
    out = _copy(dataset, tmp_path / "mixed")
    part = records.part_path(out, "train", 1)
    same_shape = list(records.open_split(out, "train"))[4:8]
    _swap_in(part, same_shape, records.features(N, O), OTHER, tmp_path / "other")
    with pytest.raises(records.RecordError) as err:
        records.open_split(out, "train")  # refused on opening, before any epoch
    message = str(err.value)
    assert message.startswith(f"{part}: record 0 (example 4 of split 'train')")
    assert f"domain_hash is {OTHER}" in message and f"metadata.json's is {HASH}" in message
    assert "\n" not in message and "--resume" in message
    rc, listed = _check_records(out, capsys)
    assert rc == 1 and len(listed) == 1 and listed[0].startswith(f"broken: {part}: record 0 ")
    assert OTHER in listed[0] and HASH in listed[0]


def test_every_record_read_is_checked_not_only_the_first_of_its_shard(dataset, tmp_path):
    out = _copy(dataset, tmp_path / "mixed")
    part = records.part_path(out, "train", 2)  # examples 8, 9, 10
    exs = list(records.open_split(out, "train"))[8:11]
    writer_feats = records.features(N, O)
    _swap_in(part, exs, writer_feats, HASH, tmp_path / "a")  # the same shard, rewritten
    from array_record.python import array_record_module

    serialize = records._deterministic_serializer(writer_feats)
    reader = array_record_module.ArrayRecordReader(str(part))
    good = reader.read_all()
    reader.close()
    other = records._check_example(exs[1] | {"domain_hash": OTHER}, N, O, False, OTHER)
    writer = array_record_module.ArrayRecordWriter(str(part), "group_size:1,uncompressed")
    for raw in (good[0], serialize(other), good[2]):  # record 1 of another domain
        writer.write(raw)
    writer.close()
    src = records.open_split(out, "train")  # record 0 of every shard is right
    assert src[8]["id"] == exs[0]["id"] and src[10]["id"] == exs[2]["id"]
    with pytest.raises(
        records.ShardError, match=rf"^{part}: record 1 \(example 9 .*{OTHER}"
    ) as err:
        src[9]
    # raised in a grain worker, it reaches the trainer whole
    import pickle

    again = pickle.loads(pickle.dumps(err.value))
    assert str(again) == str(err.value) and (again.shard, again.record) == (part, 1)


def test_a_shard_of_another_shape_is_named_where_it_does_not_parse(dataset, tmp_path, capsys):
    out = _copy(dataset, tmp_path / "mixed")
    part = records.part_path(out, "train", 0)
    rng = np.random.default_rng(9)
    wider = [_example(i, rng) | {"labels": np.zeros((2, 2, N + 2), bool)} for i in range(4)]
    _swap_in(part, wider, records.features(N + 2, O), HASH, tmp_path / "wide")
    with pytest.raises(records.RecordError) as err:
        records.open_split(out, "train")
    message = str(err.value)
    assert message.startswith(f"{part}: record 0 (example 0 of split 'train') does not parse")
    assert "labels" in message and "\n" not in message
    rc, listed = _check_records(out, capsys)
    assert rc == 1 and len(listed) == 1 and listed[0].startswith(f"broken: {part}: record 0 ")


def test_several_foreign_shards_are_named_in_one_line(dataset, tmp_path):
    out = _copy(dataset, tmp_path / "mixed")
    exs = list(records.open_split(out, "train"))
    for i in (0, 2):
        part = records.part_path(out, "train", i)
        _swap_in(part, exs[4 * i : 4 * i + 4], records.features(N, O), OTHER, tmp_path / str(i))
    with pytest.raises(records.RecordError) as err:
        records.open_split(out, "train")
    message = str(err.value)
    assert "2 shards of split 'train'" in message and "\n" not in message
    for i in (0, 2):
        assert f"{records.part_path(out, 'train', i)}: record 0 was built from" in message


def _without(out, name):
    (out / name).unlink()


def _write(name: str, data: bytes):
    return lambda out: (out / name).write_bytes(data)


def _edit(name: str, change):
    import json

    def apply(out):
        content = json.loads((out / name).read_text())
        change(content)
        (out / name).write_text(json.dumps(content))

    return apply


def _widen_labels(features_json: dict) -> None:
    labels = features_json["featuresDict"]["features"]["labels"]["tensor"]["shape"]
    labels["dimensions"][-1] = str(N + 1)


@pytest.mark.parametrize(
    "name, spoil, why",
    [
        ("dataset_info.json", lambda out: _without(out, "dataset_info.json"), "not found"),
        ("features.json", _write("features.json", b'{"featuresDict": '), "not valid JSON"),
        ("metadata.json", _write("metadata.json", b'{"domain_hash": "\xff"}'), "not UTF-8"),
        ("metadata.json", _write("metadata.json", b"[1, 2]"), "expected a JSON object"),
        ("metadata.json", _edit("metadata.json", lambda m: m.pop("domain_hash")), "domain_hash"),
        ("metadata.json", _edit("metadata.json", lambda m: m.update(num_objects="3")), "num_obj"),
        ("features.json", _edit("features.json", _widen_labels), "/labels/"),
        ("dataset_info.json", _edit("dataset_info.json", lambda d: d.pop("splits")), "splits"),
        ("dataset_info.json", _edit("dataset_info.json", lambda d: d.update(x=1)), "no field"),
    ],
)
def test_check_records_lists_a_broken_metadata_file_that_training_refuses(
    dataset, tmp_path, capsys, name, spoil, why
):
    out = _copy(dataset, tmp_path / "spoilt")
    spoil(out)
    rc, listed = _check_records(out, capsys)
    assert rc == 1 and len(listed) == 1, listed
    assert listed[0].startswith(f"broken: {out / name}: ") and why in listed[0]
    with pytest.raises(records.RecordError, match=f"^{out / name}: .*{why}.*--resume"):
        records.open_split(out, "train")


def test_check_records_passes_a_whole_folder_and_checks_its_metadata(dataset, capsys):
    from data_prep import check_records

    shards = sum(len(v) for v in records.list_parts(dataset[0]).values())
    assert check_records.main([str(dataset[0])]) == 0
    out = capsys.readouterr().out
    assert f"{shards} shards checked, 0 broken; 3 metadata files checked, 0 broken" in out


def test_check_records_names_a_path_that_is_no_folder(tmp_path, capsys):
    from data_prep import check_records

    (tmp_path / "a-file").write_text("x")
    for path, why in [(tmp_path / "a-file", "not a folder"), (tmp_path / "nope", "no such folder")]:
        assert check_records.main([str(path)]) == 2
        assert capsys.readouterr().err == f"error: {path}: {why}\n"


def test_records_of_the_earlier_format_are_refused_with_how_to_rebuild(tmp_path, capsys):
    """Records without the per-record domain hash (written before it existed)."""
    from array_record.python import array_record_module

    tfds = records._tfds()
    feats = records.features(N, O)
    old = tfds.features.FeaturesDict(
        {k: v for k, v in feats.items() if k != records.DOMAIN_HASH_KEY}
    )
    serialize = records._deterministic_serializer(old)
    part = records.part_path(tmp_path, "train", 0)
    part.parent.mkdir(parents=True)
    writer = array_record_module.ArrayRecordWriter(str(part), "group_size:1,uncompressed")
    rng = np.random.default_rng(6)
    for i in range(2):
        ex = records._check_example(_example(i, rng), N, O, False, HASH)
        writer.write(serialize({k: v for k, v in ex.items() if k != records.DOMAIN_HASH_KEY}))
    writer.close()
    records.finalize(tmp_path, old, {"domain_hash": HASH})
    with pytest.raises(records.RecordError, match="earlier gp_jax format.*new --out"):
        records.open_split(tmp_path, "train")
    rc, listed = _check_records(tmp_path, capsys)
    assert rc == 1 and listed == [
        f"broken: {tmp_path / 'features.json'}: records of an earlier gp_jax format, without "
        "a per-record domain_hash"
    ]


def test_training_refuses_a_mixed_folder_in_one_error_line(twentybn_data, tmp_path, capsys):
    """A build's train shard swapped for one of the same shape from another domain."""
    import shutil
    from pathlib import Path

    from gp_jax import configs, experiment

    out = tmp_path / "mixed"
    shutil.copytree(twentybn_data, out)
    meta = records.read_metadata(out)
    feats = records.features(meta["num_propositions"], meta["num_objects"])
    records.finalize(out, feats, meta)  # links again, as the build left them
    part = records.part_path(out, "train", 0)
    _swap_in(part, list(records.open_split(out, "train")), feats, OTHER, tmp_path / "other")
    repo = Path(__file__).resolve().parents[1]
    config = configs.load(repo / "configs" / "dnf_wce.py", "quick")
    config.data_dir, config.progress = str(out), False
    work = tmp_path / "run"
    assert experiment.run(config, work) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {part}: record 0 ")
    assert OTHER in err[0] and meta["domain_hash"] in err[0]
    assert not (work / "checkpoints").exists()  # refused before training
