"""Tests of gp_jax.infer: Predictor.restore from the checkpoint alone, predict, the CLI."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest
from PIL import Image
from test_train_support import H, W, make_batch, tiny_config, tiny_layout

from gp_jax import checkpoint, infer, model, train

BOXES = {"hand": [1.0, 2.0, 20.0, 25.0], "a": [8.0, 4.0, 30.0, 31.0]}  # "b" is absent


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A checkpoint written the way fit writes it, after one training step."""
    workdir = tmp_path_factory.mktemp("infer")
    config, layout = tiny_config(), tiny_layout()
    batch = make_batch(np.random.default_rng(0))
    state = train.create_train_state(config, jax.random.PRNGKey(5), layout, batch, 2)
    state, _ = train.make_steps(config, layout, 2).train_step(state, batch)
    state = jax.device_get(state)
    meta = train.checkpoint_metadata(config, layout, steps_per_epoch=2, extra={"epoch": 1})
    with checkpoint.Checkpointer(workdir / "checkpoints") as ckpt:
        ckpt.save(1, state, meta)
    image = np.random.default_rng(1).integers(0, 256, (H, W, 3), dtype=np.uint8)
    return workdir, state, image


def _reference(state, image, boxes):
    """Probabilities straight from the model (no checkpoint), objects in layout order."""
    layout = tiny_layout()
    net = train.build_net(tiny_config(), layout)
    arr = np.zeros((1, len(layout.objects), 4), np.float32)
    present = np.zeros((1, len(layout.objects)), bool)
    for name, box in boxes.items():
        arr[0, layout.objects.index(name)] = box
        present[0, layout.objects.index(name)] = True
    logits, valid = jax.jit(net.apply)(
        state.variables, model.normalize_images(image[None]), arr, present, layout.table
    )
    probs = jax.nn.sigmoid(np.asarray(logits)[0, layout.prop_combination, layout.prop_predicate])
    return np.asarray(probs), np.asarray(valid)[0, layout.prop_combination]


def test_restored_predictor_reproduces_the_trained_model(trained):
    workdir, state, image = trained
    predictor = infer.Predictor.restore(workdir)  # a fit workdir works as well as its checkpoints/
    assert predictor.layout.to_json() == tiny_layout().to_json()
    probs = predictor.predict(image, BOXES)
    want, valid = _reference(state, image, BOXES)
    layout = tiny_layout()
    expected_keys = {p for p, v in zip(layout.propositions, valid, strict=True) if v}
    assert set(probs) == expected_keys
    assert not any("b" in p.replace("(", " ").replace(",", " ").split() for p in probs)
    for n, prop in enumerate(layout.propositions):
        if prop in probs:
            assert probs[prop] == pytest.approx(float(want[n]), abs=1e-6)


def test_predict_batch_agrees_with_predict_and_marks_absent_objects_nan(trained):
    workdir, _, image = trained
    predictor = infer.Predictor.restore(workdir / "checkpoints", step=1)
    images = np.stack([image, image[::-1]])
    batch = predictor.predict_batch(images, [BOXES, {"b": [0, 0, 10, 10]}])
    assert batch.shape == (2, len(tiny_layout().propositions))
    single = predictor.predict(image, BOXES)
    for n, prop in enumerate(predictor.layout.propositions):
        if prop in single:
            assert batch[0, n] == pytest.approx(single[prop], abs=1e-6)
        else:
            assert np.isnan(batch[0, n])
    assert not np.isnan(batch[1, predictor.layout.propositions.index("visible(b)")])
    assert np.isnan(batch[1, predictor.layout.propositions.index("visible(a)")])
    with pytest.raises(ValueError, match="unknown object 'cup'"):
        predictor.predict(image, {"cup": [0, 0, 1, 1]})
    with pytest.raises(ValueError, match="uint8"):
        predictor.predict_batch(images.astype(np.float32), [BOXES, BOXES])


def test_cli_prints_a_sorted_table(trained, tmp_path, capsys):
    workdir, _, image = trained
    image_path, boxes_path = tmp_path / "frame.png", tmp_path / "boxes.json"
    Image.fromarray(image).save(image_path)
    boxes_path.write_text(json.dumps(BOXES))
    rc = infer.main(
        ["--checkpoint", str(workdir / "checkpoints"), "--image", str(image_path),
         "--boxes", str(boxes_path)]
    )  # fmt: skip
    out = capsys.readouterr()
    assert rc == 0
    rows = [line for line in out.out.splitlines()[2:] if line.startswith("|")]
    values = [float(r.split("|")[2]) for r in rows]
    assert values == sorted(values, reverse=True) and len(values) > 0
    assert "without pretrained backbone weights" in out.err


def test_cli_errors_name_the_bad_input(trained, tmp_path, capsys):
    workdir, _, image = trained
    image_path = tmp_path / "frame.png"
    Image.fromarray(image).save(image_path)
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"hand": [1, 2, 3]')
    not_image = tmp_path / "notes.txt"
    not_image.write_text("hello")
    cases = [
        (["--checkpoint", str(tmp_path / "nope"), "--image", str(image_path), "--boxes", "{}"],
         "nope does not exist"),
        (["--checkpoint", str(not_image), "--image", str(image_path), "--boxes", "{}"],
         "notes.txt is not a folder"),
        (["--checkpoint", str(workdir), "--image", str(not_image), "--boxes", "{}"],
         "notes.txt: not a readable image"),
        (["--checkpoint", str(workdir), "--image", str(image_path), "--boxes", str(bad_json)],
         "bad.json:1:"),
        (["--checkpoint", str(workdir), "--image", str(image_path), "--boxes",
          '{"hand": [1, 2]}'], "box of 'hand'"),
        (["--checkpoint", str(tmp_path), "--image", str(image_path), "--boxes", "{}"],
         "no checkpoint"),
    ]  # fmt: skip
    for argv, message in cases:
        assert infer.main(argv) == 2
        assert message in capsys.readouterr().err


def test_input_size_in_metadata_resizes_like_the_training_pipeline(trained):
    from gp_jax.data.images import resize_and_pad

    workdir, _, image = trained
    plain = infer.Predictor.restore(workdir)
    sized = infer.Predictor(
        plain.net,
        plain.variables,
        plain.layout,
        {**plain.metadata, "input": {"height": H, "width": W, "target_height": H}},
    )
    big = np.repeat(np.repeat(image, 2, axis=0), 2, axis=1)  # [2H, 2W, 3]
    big_boxes = {k: [2 * v for v in box] for k, box in BOXES.items()}
    got = sized.predict(big, big_boxes)
    names = list(big_boxes)
    small, small_boxes = resize_and_pad(
        big, np.array([big_boxes[k] for k in names], np.float32), H, W, H
    )
    want = plain.predict(small, dict(zip(names, small_boxes.tolist(), strict=True)))
    assert got.keys() == want.keys()
    for k in got:
        assert got[k] == pytest.approx(want[k], abs=1e-6)
    with pytest.raises(ValueError, match="metadata 'input'"):
        infer.Predictor(plain.net, plain.variables, plain.layout, {"input": {"height": 3}})


def test_input_size_reads_the_new_and_the_older_metadata_keys():
    want = {"height": 64, "width": 128, "target_height": 64}
    assert infer.input_size({"input": want}) == want
    assert infer.input_size({"data": {**want, "num_workers": 0}}) == want  # 20BN before `input`
    assert infer.input_size({"data": {**want, "target_height": 0}})["target_height"] is None
    assert infer.input_size({"image_size": 64}) == {
        "height": 64,
        "width": 64,
        "target_height": None,
    }
    assert infer.input_size({}) is None
    with pytest.raises(ValueError, match="metadata 'input'"):
        infer.input_size({"input": {"height": 3}})


def test_checkpoints_with_the_older_size_keys_predict_like_new_ones(trained, tmp_path):
    """One trained state saved with metadata "input" (config.input), "data" (20BN before) and
    "image_size" (Gridworld before): a raw frame twice the training size predicts alike, and
    as the network does on the pipeline's view of it."""
    from test_train_support import network_on

    from configs import base as base_config
    from gp_jax.data import images

    _, state, image = trained
    layout = tiny_layout()
    raw = np.asarray(Image.fromarray(image).resize((2 * W, 2 * H)))  # [2H, 2W, 3]
    raw_boxes = {k: [2 * v for v in b] for k, b in BOXES.items()}
    config = tiny_config()
    config.input = base_config.input_config(H, W)
    metas = {
        "input": train.checkpoint_metadata(config, layout, steps_per_epoch=2),
        "data": train.checkpoint_metadata(
            tiny_config(), layout, steps_per_epoch=2,
            extra={"data": {"height": H, "width": W, "target_height": 0}},
        ),
        "image_size": train.checkpoint_metadata(
            tiny_config(), layout, steps_per_epoch=2, extra={"image_size": H}
        ),
    }  # fmt: skip
    predictions = {}
    for key, meta in metas.items():
        with checkpoint.Checkpointer(tmp_path / key / "checkpoints") as ckpt:
            ckpt.save(1, state, meta)
        predictor = infer.Predictor.restore(tmp_path / key)
        assert predictor.input_size == {"height": H, "width": W, "target_height": None}, key
        predictions[key] = predictor.predict(raw, raw_boxes)
    arr = np.zeros((len(layout.objects), 4), np.float32)
    present = np.zeros(len(layout.objects), bool)
    for name, box in raw_boxes.items():
        arr[layout.objects.index(name)], present[layout.objects.index(name)] = box, True
    view, view_boxes = images.prepare_frame(raw, arr, present, H, W)
    np.testing.assert_allclose(view_boxes[present], 0.5 * arr[present])  # halved with the frame
    want = network_on(predictor, view, view_boxes, present)
    for key, probs in predictions.items():
        assert probs == predictions["input"], key
        for n, prop in enumerate(layout.propositions):
            if prop in probs:
                assert probs[prop] == pytest.approx(float(want[n]), abs=1e-6), (key, prop)


def test_an_uncalibrated_checkpoint_restores_and_says_so(trained, tmp_path, capsys):
    workdir, _, image = trained
    predictor = infer.Predictor.restore(workdir)
    assert not predictor.calibrated and predictor.temperatures is None
    np.testing.assert_array_equal(predictor.inverse_temperature(), 1.0)
    Image.fromarray(image).save(tmp_path / "frame.png")
    argv = ["--checkpoint", str(workdir), "--image", str(tmp_path / "frame.png"), "--boxes",
            json.dumps(BOXES)]  # fmt: skip
    assert infer.main(argv) == 0
    assert "no temperatures: probabilities uncalibrated" in capsys.readouterr().err


def test_temperatures_in_the_metadata_scale_the_logits(trained):
    workdir, state, image = trained
    plain = infer.Predictor.restore(workdir)
    temps = {p: 0.5 + i for i, p in enumerate(plain.layout.predicates)}
    calibrated = infer.Predictor(
        plain.net, plain.variables, plain.layout, {**plain.metadata, "temperatures": temps}
    )
    assert calibrated.calibrated
    before, after = plain.predict(image, BOXES), calibrated.predict(image, BOXES)
    assert set(before) == set(after)
    layout = plain.layout
    for n, prop in enumerate(layout.propositions):
        if prop in before:
            logit = np.log(before[prop]) - np.log1p(-before[prop])
            t = temps[layout.predicates[layout.prop_predicate[n]]]
            assert after[prop] == pytest.approx(1 / (1 + np.exp(-logit / t)), abs=1e-5), prop
    with pytest.raises(ValueError, match="temperatures"):
        infer.Predictor(plain.net, plain.variables, layout, {"temperatures": {"x": 1.0}})


def test_predict_state_decodes_with_the_stored_domain_and_box_evidence(trained, tmp_path, capsys):
    from test_train_support import tiny_pddl

    from gp_jax.pddl import stored
    from gp_jax.pddl.evidence import BoxEvidence

    workdir, _, image = trained
    plain = infer.Predictor.restore(workdir)
    with pytest.raises(ValueError, match="no stored domain"):
        plain.predict_state(image, BOXES)
    spec = BoxEvidence(visible="visible", contact=("in",), margin=0.0)
    meta = {**plain.metadata, **stored.pddl_metadata(tiny_pddl()), "box_evidence": spec.to_dict()}
    predictor = infer.Predictor(plain.net, plain.variables, plain.layout, meta)
    probs = predictor.predict(image, BOXES)
    state = predictor.predict_state(image, BOXES)
    assert set(state) == set(probs)  # propositions about "b" (no box) are left out
    # the tiny domain has no axioms: the decoder keeps each proposition's own side, except
    # where the boxes decide: the boxed objects are visible
    for prop, p in probs.items():
        want = True if prop.startswith("visible(") else p > 0.5
        assert state[prop] == want, prop
    # "a" far from the hand: in(a, hand) is false whatever the network says
    far = {"hand": [1.0, 2.0, 5.0, 5.0], "a": [20.0, 20.0, 30.0, 31.0]}
    assert predictor.predict_state(image, far)["in(a, hand)"] is False
    # the command line, from a checkpoint that stores the domain
    with checkpoint.Checkpointer(tmp_path / "ck") as ckpt:
        ckpt.save(1, jax.device_get(trained[1]), meta)
    Image.fromarray(image).save(tmp_path / "frame.png")
    argv = ["--checkpoint", str(tmp_path / "ck"), "--image", str(tmp_path / "frame.png"),
            "--boxes", json.dumps(far), "--state"]  # fmt: skip
    assert infer.main(argv) == 0
    out = capsys.readouterr().out
    rows = [r.split("|") for r in out.splitlines()[2:] if r.startswith("|")]
    assert {r[1].strip(): r[2].strip() == "yes" for r in rows} == predictor.predict_state(
        image, far
    )


def test_boxes_past_the_frame_edge_predict_as_their_clipped_boxes(trained):
    """A box partly outside the frame predicts as its part inside, one wholly outside as the
    empty box on the nearest edge: the records clip boxes so, and the network trained on them."""
    workdir, _, image = trained  # [H, W] = [32, 32]
    predictor = infer.Predictor.restore(workdir)
    outside = {"hand": [-6.0, 3.0, 20.0, 45.0], "a": [40.0, -30.0, 70.0, -2.0]}
    clipped = {"hand": [0.0, 3.0, 20.0, 32.0], "a": [32.0, 0.0, 32.0, 0.0]}
    assert predictor.predict(image, outside) == predictor.predict(image, clipped)
    order = list(predictor.layout.objects)
    arrays = [np.zeros((1, len(order), 4), np.float64) for _ in range(2)]
    for arr, boxes in zip(arrays, (outside, clipped), strict=True):
        for name, box in boxes.items():
            arr[0, order.index(name)] = box
    present = np.array([[o in outside for o in order]])
    np.testing.assert_array_equal(
        predictor.predict_batch(image[None], arrays[0], present),
        predictor.predict_batch(image[None], arrays[1], present),
    )


def test_raw_boxes_are_prepared_as_the_pipeline_prepares_their_records(trained, twentybn_data):
    """The 20BN sample's boxes past the frame edge, given raw to the Predictor, reach the
    network as the training pipeline's view of the records the build wrote from them."""
    from gp_jax.data import images, pipeline, records
    from gp_jax.envs.twentybn import ssv2

    plain = infer.Predictor.restore(trained[0])
    size = {"height": 48, "width": 96, "target_height": 48}
    predictor = infer.Predictor(plain.net, plain.variables, plain.layout, {"input": size})
    view = pipeline.PipelineConfig(batch_size=1, **size)
    raw: dict = {}
    checked = 0
    for split in ("train", "val", "test"):
        for ex in records.open_split(twentybn_data, split):
            objects = [str(o) for o in ex["objects"]]
            raw = raw or ssv2.read_boxes([twentybn_data.parent / "sample" / "boxes"], objects)
            vb = raw[str(ex["id"])]
            for phase in ("pre", "post"):
                for k, t in enumerate(ex[f"{phase}_frame_index"]):
                    frame = images.decode_jpeg(ex[f"{phase}_frames"][k])
                    h, w = frame.shape[:2]
                    f = int(np.flatnonzero(vb.frames == t)[0])
                    boxes, present = vb.boxes[f], vb.present[f]
                    b = boxes[present]
                    if not (
                        b.min(initial=0) < 0 or (b[:, 0::2] > w).any() or (b[:, 1::2] > h).any()
                    ):
                        continue  # inside the frame: nothing to clip
                    want_image, want_boxes, want_present = pipeline.phase_view(ex, phase, k, view)
                    np.testing.assert_array_equal(want_present, present)
                    got_image, got_boxes = predictor.prepare(
                        frame[None], boxes[None], present[None]
                    )
                    np.testing.assert_array_equal(got_boxes[0], want_boxes)
                    np.testing.assert_array_equal(got_image[0], want_image)
                    checked += 1
    assert checked > 0  # the sample has boxes past the frame edge


def test_a_flipped_or_overflowing_box_is_refused_as_the_build_refuses_it(trained):
    """A box the build skips as malformed (x2 < x1, y2 < y1, not finite as float32) is a
    ValueError naming the object, never a prediction or an overflow warning."""
    import warnings

    workdir, _, image = trained
    predictor = infer.Predictor.restore(workdir)
    hand = predictor.layout.objects.index("hand")
    cases = [
        ([30.0, 2.0, 10.0, 25.0], "x2 < x1"),
        ([1.0, 25.0, 10.0, 2.0], "y2 < y1"),
        ([1e308, 2.0, 1e308, 25.0], "not finite as float32"),
        ([float("nan"), 2.0, 10.0, 25.0], "not finite as float32"),
        ([1.0, 2.0, 10, "25"], "4 numbers"),
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow in a cast either
        for box, message in cases:
            with pytest.raises(ValueError, match=rf"boxes\['hand'\]: .*{message}"):
                predictor.predict(image, {**BOXES, "hand": box})
            if isinstance(box[-1], str):
                continue
            arr = np.zeros((1, len(predictor.layout.objects), 4))
            arr[0, hand] = box
            with pytest.raises(ValueError, match=rf"boxes\[0, {hand}\] \(hand\): .*{message}"):
                predictor.predict_batch(image[None], arr)
            # a bad row of an absent object is not looked at
            present = np.ones((1, len(predictor.layout.objects)), bool)
            present[0, hand] = False
            probs = predictor.predict_batch(image[None], arr, present)
            assert np.isnan(probs[0, predictor.layout.propositions.index("visible(hand)")])


def _png_rgb16(path, rgb: np.ndarray) -> None:
    """Writes uint16 [h, w, 3] as a 16-bit RGB PNG (Pillow cannot write one)."""
    import struct
    import zlib

    h, w, _ = rgb.shape
    rows = b"".join(b"\0" + row.astype(">u2").tobytes() for row in rgb)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    header = struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows))
        + chunk(b"IEND", b"")
    )  # fmt: skip


def test_images_of_every_mode_read_as_8_bit_rgb_or_are_refused(tmp_path):
    """16-bit grey reads as its high byte, as Pillow reads the same grey in 16-bit RGB; the
    8-bit modes read as Pillow converts them; 32-bit and float pixels are refused."""
    grey = (np.arange(24 * 40, dtype=np.uint32).reshape(24, 40) * 68).astype(np.uint16)
    Image.fromarray(grey).save(tmp_path / "grey16.png")
    assert Image.open(tmp_path / "grey16.png").mode.startswith("I")
    _png_rgb16(tmp_path / "rgb16.png", np.repeat(grey[..., None], 3, axis=-1))
    got = infer.load_image(tmp_path / "grey16.png")
    assert got.dtype == np.uint8 and got.shape == (24, 40, 3)
    np.testing.assert_array_equal(got, infer.load_image(tmp_path / "rgb16.png"))
    np.testing.assert_array_equal(got[..., 1], grey >> 8)
    rgb = np.random.default_rng(0).integers(0, 256, (24, 40, 3), dtype=np.uint8)
    pictures = {
        "palette.png": Image.fromarray(rgb).quantize(16),
        "bits.png": Image.fromarray(rgb).convert("1"),
        "grey_alpha.png": Image.fromarray(rgb).convert("LA"),
        "rgba.png": Image.fromarray(rgb).convert("RGBA"),
        "cmyk.tif": Image.fromarray(rgb).convert("CMYK"),
    }
    for name, picture in pictures.items():
        picture.save(tmp_path / name)
        with Image.open(tmp_path / name) as im:
            want = np.asarray(im.convert("RGB"))
        np.testing.assert_array_equal(infer.load_image(tmp_path / name), want, err_msg=name)
    Image.fromarray(grey.astype(np.int32) * 1000).save(tmp_path / "int32.tif")
    Image.fromarray(grey.astype(np.float32)).save(tmp_path / "float.tif")
    with pytest.raises(ValueError, match=r"int32\.tif: 32-bit integer pixels \(mode I\)"):
        infer.load_image(tmp_path / "int32.tif")
    with pytest.raises(ValueError, match=r"float\.tif: floating-point pixels \(mode F\)"):
        infer.load_image(tmp_path / "float.tif")


def test_an_image_too_large_or_empty_is_a_clear_error(trained, tmp_path, capsys, monkeypatch):
    """Past Pillow's decompression-bomb limit (a 20000 x 20000 PNG; here the limit made small):
    one error line naming the file; a 0 x 0 image: a ValueError, not a division by zero."""
    workdir, _, image = trained
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 100)
    Image.fromarray(image).save(tmp_path / "huge.png")  # 32 x 32 > twice the limit
    argv = ["--checkpoint", str(workdir), "--image", str(tmp_path / "huge.png"), "--boxes", "{}"]
    assert infer.main(argv) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith(f"error: {tmp_path / 'huge.png'}: image too large") and err.count("\n") == 1
    )
    monkeypatch.undo()
    plain = infer.Predictor.restore(workdir)
    sized = infer.Predictor(
        plain.net, plain.variables, plain.layout, {"input": {"height": H, "width": W}}
    )
    for predictor in (plain, sized):
        with pytest.raises(ValueError, match="0 x 0 pixels, expected a non-empty image"):
            predictor.predict(np.zeros((0, 0, 3), np.uint8), BOXES)


def test_hostile_boxes_arguments_are_one_line_usage_errors(trained, tmp_path, capsys):
    workdir, _, image = trained
    Image.fromarray(image).save(tmp_path / "frame.png")
    (tmp_path / "latin1.json").write_bytes('{"h\xe4nd": [1, 2, 3, 4]}'.encode("latin-1"))
    cases = [
        ('{"hand": ' + "[" * 10_000 + "]" * 10_000 + "}", "--boxes: JSON nested too deeply"),
        ('{"hand": [1, 2, 3, 4], "hand": [1, 2, 3, 5]}', "key 'hand' appears twice"),
        ('{"hand": [1, 2, 3, 1' + "0" * 5000 + "]}", "not finite as float32"),
        ('{"hand": [1e308, 2, 1e308, 4]}', "not finite as float32"),
        ('{"hand": [30, 2, 10, 40]}', "box of 'hand': box [30.0, 2.0, 10.0, 40.0] has x2 < x1"),
        (str(tmp_path / "latin1.json"), "latin1.json: cannot read boxes file"),
    ]
    for boxes, message in cases:
        argv = ["--checkpoint", str(workdir), "--image", str(tmp_path / "frame.png"),
                "--boxes", boxes]  # fmt: skip
        assert infer.main(argv) == 2, message
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and err.count("\n") == 1, err
    # no boxes: an empty table, and a line that says why
    argv = ["--checkpoint", str(workdir), "--image", str(tmp_path / "frame.png"), "--boxes", "{}"]
    assert infer.main(argv) == 0
    assert "note: no proposition has a box for each of its objects" in capsys.readouterr().err
