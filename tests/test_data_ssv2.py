"""Readers of SSv2 label files and Something-Else boxes: formats and errors."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from gp_jax.envs.twentybn import ssv2
from gp_jax.envs.twentybn.source import SomethingElseBoxes

OBJECTS = ("hand", "a", "b", "c")


def _write(path: Path, data) -> Path:
    path.write_text(json.dumps(data))
    return path


def _labels(d: Path, scheme: int) -> None:
    names = ssv2.LABEL_SCHEMES[scheme]
    _write(d / names["labels"], {"Putting something into something": "106"})
    _write(
        d / names["train"],
        [
            {
                "id": "5",
                "label": "putting pen into cup",
                "template": "Putting [something] into [something]",
                "placeholders": ["pen", "cup"],
            }
        ],  # fmt: skip
    )
    _write(d / names["test"], [{"id": "9"}])


@pytest.mark.parametrize("scheme", [0, 1])
def test_both_label_naming_schemes(tmp_path, scheme):
    _labels(tmp_path, scheme)
    labels = ssv2.read_labels(tmp_path)
    assert labels.class_id("Putting [something] into [something]") == 106
    (entry,) = labels.entries["train"]
    assert entry.placeholders == ("pen", "cup") and entry.split == "train"
    assert labels.entries["test"][0].template is None
    assert "validation" not in labels.entries  # optional file


def test_slot_with_more_words_counts_once():
    t = "Tipping [something] with [something in it] over, so [something in it] falls out"
    assert ssv2.num_slots(t) == 3
    assert ssv2.template_key(t) == (
        "Tipping something with something in it over, so something in it falls out"
    )


def test_placeholder_count_must_match_slots(tmp_path):
    _labels(tmp_path, 1)
    _write(
        tmp_path / "train.json",
        [
            {
                "id": "5",
                "label": "x",
                "template": "Putting [something] into [something]",
                "placeholders": ["pen"],
            }
        ],  # fmt: skip
    )
    with pytest.raises(
        ssv2.Ssv2FormatError, match=r"train\.json: entry 0 \(id 5\): 1 placeholders for 2"
    ):
        ssv2.read_labels(tmp_path)


def test_malformed_labels_json_names_file_and_position(tmp_path):
    _labels(tmp_path, 1)
    (tmp_path / "labels.json").write_text('{\n "a": "1",\n "b" "2"\n}')
    with pytest.raises(ssv2.Ssv2FormatError, match=r"labels\.json:3:6 \(char 18\): malformed JSON"):
        ssv2.read_labels(tmp_path)


def test_missing_label_files_say_what_was_expected(tmp_path):
    with pytest.raises(ssv2.Ssv2FormatError, match="labels.json or something-something-v2"):
        ssv2.resolve_labels_dir(tmp_path)


def _frame(vid: str, n: int, boxes: list[tuple[str, tuple]]) -> dict:
    return {
        "name": f"{vid}/{n:04d}.jpg",
        "labels": [
            {
                "box2d": dict(zip(("x1", "y1", "x2", "y2"), b, strict=True)),
                "standard_category": c,
                "category": "x",
                "gt_annotation": "object",
            }
            for c, b in boxes
        ],  # fmt: skip
        "gt_placeholders": ["pen"],
        "nr_instances": len(boxes),
    }


def test_boxes_map_categories_merge_two_hands_and_keep_edges(tmp_path):
    part = _write(
        tmp_path / "bounding_box_smthsmth_part1.json",
        {
            "5": [
                _frame(
                    "5",
                    2,
                    [
                        ("hand", (0, 0, 10, 10)),
                        ("hand", (20, 5, 30, 12)),
                        ("0000", (-5, 3, 500, 9)),
                    ],
                ),
                _frame("5", 1, [("0001", (1, 2, 3, 4))]),
            ]
        },  # fmt: skip
    )
    seen: set[str] = set()
    vb = ssv2.read_boxes([tmp_path], OBJECTS, seen=seen)["5"]
    assert seen == {"5"} and ssv2.box_files([tmp_path]) == [part]
    assert vb.frames.tolist() == [0, 1]  # sorted, 0-based
    np.testing.assert_array_equal(vb.present, [[0, 0, 1, 0], [1, 1, 0, 0]])
    np.testing.assert_array_equal(vb.boxes[1, 0], [0, 0, 30, 12])  # union of the two hands
    np.testing.assert_array_equal(vb.boxes[1, 1], [-5, 3, 500, 9])  # not clipped here


def test_box_records_without_names_are_reported_with_video(tmp_path):
    _write(tmp_path / "bounding_box_smthsmth_part2.json", {"7": [{"labels": []}]})
    with pytest.raises(ssv2.Ssv2FormatError, match=r"part2\.json: video 7: frame record 0"):
        ssv2.read_boxes([tmp_path], OBJECTS)
    _write(
        tmp_path / "bounding_box_smthsmth_part2.json", {"7": [{"name": "7/x.jpg", "labels": []}]}
    )
    with pytest.raises(ssv2.Ssv2FormatError, match="expected '<id>/NNNN.jpg'"):
        ssv2.read_boxes([tmp_path], OBJECTS)


def _stream(path: Path, chunk: int) -> list:
    with open(path, encoding="utf-8") as f:
        return list(ssv2._JsonObjectStream(path, f, chunk=chunk).members())


def _box_json(rng: np.random.Generator, videos: int) -> dict:
    out = {}
    for v in rng.choice(10_000, videos, replace=False):
        vid = str(v)
        frames = []
        for n in range(1, int(rng.integers(1, 6))):
            cats = rng.choice(["hand", "0000", "0001", "0002", "9"], int(rng.integers(0, 4)))
            boxes = [(str(c), tuple(np.round(rng.uniform(-20, 500, 4), 2))) for c in cats]
            frames.append(_frame(vid, n, boxes))
        out[vid] = frames
    return out


@pytest.mark.parametrize("chunk", [1, 7, 64, 1 << 20])
@pytest.mark.parametrize("indent", [None, 1])
def test_streamed_members_equal_json_loads_for_any_window(tmp_path, chunk, indent):
    data = _box_json(np.random.default_rng(chunk), 12)
    data['é"x'] = [1e300, -0.5, True, None, "a\nb\u00e9", {"k": []}]  # escapes, numbers
    path = tmp_path / "bounding_box_smthsmth_part1.json"
    path.write_text(json.dumps(data, indent=indent, ensure_ascii=False), encoding="utf-8")
    assert _stream(path, chunk) == list(data.items())


@pytest.mark.parametrize("seed", range(12))
def test_a_streamed_syntax_error_has_the_position_json_gives(tmp_path, seed):
    rng = np.random.default_rng(seed)
    text = json.dumps(_box_json(rng, 6), indent=int(rng.integers(0, 3)) or None)
    path = tmp_path / "bounding_box_smthsmth_part3.json"
    where = None
    while where is None:  # a random change that breaks the JSON (most do)
        pos = int(rng.integers(1, len(text)))
        bad = text[:pos] + str(rng.choice(["x", "}", ",", "]", '"', "::", "\n"])) + text[pos:]
        bad = bad[: len(bad) - int(rng.integers(0, 2))]  # sometimes cut off, too
        try:
            json.loads(bad)
        except json.JSONDecodeError as e:
            where = f"{path}:{e.lineno}:{e.colno} (char {e.pos}): malformed JSON: {e.msg}"
    path.write_text(bad)
    for chunk in (3, 50, 1 << 20):
        with pytest.raises(ssv2.Ssv2FormatError) as info:
            _stream(path, chunk)
        assert str(info.value) == where


def test_a_video_in_two_parts_is_merged_and_a_top_level_list_is_refused(tmp_path):
    _write(
        tmp_path / "bounding_box_smthsmth_part1.json",
        {"5": [_frame("5", 1, [("hand", (0, 0, 1, 1))]), _frame("5", 3, [])]},
    )
    _write(
        tmp_path / "bounding_box_smthsmth_part2.json",
        {"5": [_frame("5", 2, [("0000", (1, 1, 2, 2))]), _frame("5", 3, [("0001", (0, 0, 4, 4))])]},
    )
    vb = ssv2.read_boxes([tmp_path], OBJECTS)["5"]
    assert vb.frames.tolist() == [0, 1, 2]
    np.testing.assert_array_equal(vb.present, [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0]])
    parts = [i for i, _, _ in ssv2.iter_boxes([tmp_path], OBJECTS)]
    assert parts == [0, 1]
    _write(tmp_path / "bounding_box_smthsmth_part3.json", [{"5": []}])
    with pytest.raises(ssv2.Ssv2FormatError, match=r"part3\.json:1:1 \(char 0\).*expected '\{'"):
        ssv2.read_boxes([tmp_path], OBJECTS)


def test_the_box_source_of_a_beam_build_reads_and_merges_as_read_boxes(tmp_path):
    """What a distributed build's workers get (`Listing.box_source`): it survives pickling,
    reads one file at a time only the kept videos, and merging a video's files in file
    order gives the local reader's boxes."""
    _write(
        tmp_path / "bounding_box_smthsmth_part1.json",
        {"5": [_frame("5", 1, [("hand", (0, 0, 1, 1))]), _frame("5", 3, [])],
         "6": [_frame("6", 1, [("0000", (0, 0, 2, 2))])]},
    )  # fmt: skip
    _write(
        tmp_path / "bounding_box_smthsmth_part2.json",
        {"5": [_frame("5", 2, [("0000", (1, 1, 2, 2))]), _frame("5", 3, [("0001", (0, 0, 4, 4))])]},
    )
    files = tuple(str(p) for p in ssv2.box_files([tmp_path]))
    src = pickle.loads(pickle.dumps(SomethingElseBoxes(files, OBJECTS, ssv2.DEFAULT_CATEGORIES)))
    per_file = [dict(src.read(f, {"5"})) for f in src.files]
    assert [list(d) for d in per_file] == [["5"], ["5"]]  # "6" is not kept
    merged = src.merge(per_file[0]["5"], per_file[1]["5"])
    local = ssv2.read_boxes([tmp_path], OBJECTS)["5"]
    for field in ("frames", "boxes", "present"):
        np.testing.assert_array_equal(getattr(merged, field), getattr(local, field))
    assert merged.frames.tolist() == [0, 1, 2]


def test_an_id_that_is_not_a_file_name_never_becomes_a_path(tmp_path):
    _labels(tmp_path, 0)
    names = ssv2.LABEL_SCHEMES[0]
    train = json.loads((tmp_path / names["train"]).read_text())
    train.append({**train[0], "id": "../x"})
    _write(tmp_path / names["train"], train)
    listing = ssv2.listing(ssv2.read_labels(tmp_path), [], tmp_path / "videos", OBJECTS,
                           lambda record: "put-into(a, b)")  # fmt: skip
    assert [c.id for c in listing.candidates] == ["5"]
    assert listing.skipped["bad_record"] == ["../x"]
    assert "not a plain file name" in listing.details["../x"]
    # a file written per id stays in its folder, and distinct ids get distinct files
    from gp_jax.data.listing import id_file_name

    names_of = {v: id_file_name(v, ".png") for v in ("123", "../x", "a/x", "..", "x y")}
    assert names_of["123"] == "123.png"
    for v, name in names_of.items():
        assert "/" not in name and not name.startswith(".") and name.endswith(".png"), (v, name)
    assert len(set(names_of.values())) == len(names_of)
