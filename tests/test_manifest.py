"""The manifest format: a malformed line is skipped with its place and loses nothing else."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from data_prep import build_shards, make_example
from gp_jax.data import build as bd
from gp_jax.data import build_stages as stages
from gp_jax.data import example, images, manifest, records
from gp_jax.data.keyframes import OVERLAP, select_in_span

CONFIG = bd.BuildConfig(frames_per_phase=2, videos_per_shard=4)


@pytest.fixture(scope="module")
def collection(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("example")
    example.make_example(out, videos=5, seconds=0.5, seed=3)
    return out


def _domain(root: Path) -> bd.Domain:
    return stages.domain_from_files(
        root / "domain.pddl", root / "problem.pddl", volatile=("visible",)
    )


def _lines(root: Path) -> list[dict]:
    return [json.loads(x) for x in (root / "manifest.jsonl").read_text().splitlines()]


def test_the_shipped_schema_is_valid_and_accepts_the_example(collection):
    import jsonschema

    jsonschema.Draft202012Validator.check_schema(manifest.schema())
    validator = jsonschema.Draft202012Validator(manifest.schema())
    for entry in _lines(collection):
        assert not list(validator.iter_errors(entry))
    assert list(validator.iter_errors({"id": "x", "video": "v.webm", "call": "pick-up(cube)"}))


def test_the_default_build_writes_every_video_of_the_default_example(tmp_path, capsys):
    """BUILD.md's first two commands, as a newcomer runs them: nothing is lost."""
    src, out = tmp_path / "example", tmp_path / "records"
    assert make_example.main(["--out", str(src)]) == 0
    rc = build_shards.main(
        ["--manifest", str(src / "manifest.jsonl"), "--domain", str(src / "domain.pddl"),
         "--problem", str(src / "problem.pddl"), "--volatile", "visible", "--out", str(out),
         "--no-progress"]
    )  # fmt: skip
    assert rc == 0
    report = json.loads((out / stages.REPORT_FILE).read_text())
    assert report["counts"]["skipped"] == 0, report["details"]
    assert report["counts"]["written"] == len(_lines(src)) == 40


def test_each_malformed_line_is_skipped_with_its_place(collection, tmp_path):
    good = _lines(collection)
    inline = next(e for e in good if isinstance(e["boxes"], dict) and e["video"].endswith(".webm"))
    first = min(inline["boxes"], key=int)
    bad = {
        "missing": {**inline, "id": "missing", "video": "videos/nowhere.webm"},
        "fly": {**inline, "id": "fly", "call": "fly(cube)"},
        "table": {**inline, "id": "table", "call": "pick-up(table)"},
        "ghost": {**inline, "id": "ghost", "objects": {**inline["objects"], "bowl": "bowl-9"}},
        "edge": {
            **inline,
            "id": "edge",
            "boxes": {
                **inline["boxes"],
                **{
                    t: {
                        **b,
                        "cube-1": [
                            b["cube-1"][0] - 200,
                            b["cube-1"][1],
                            b["cube-1"][2] + 200,
                            b["cube-1"][3] + 99,
                        ],
                    }
                    for t, b in inline["boxes"].items()
                    if "cube-1" in b
                },
            },
        },
        "short_box": {**inline, "id": "short_box", "boxes": {first: {"hand": [1, 2, 3]}}},
        "flipped": {**inline, "id": "flipped", "boxes": {first: {"hand": [30, 2, 10, 40]}}},
        "no_side_file": {**inline, "id": "no_side_file", "boxes": "boxes/nothing.json"},
        "twin": {**inline, "id": "twin", "objects": {"cube": "cube-1", "bowl": "cube-1"}},
    }
    path = tmp_path / "manifest.jsonl"
    lines = [json.dumps(e) for e in good] + [json.dumps(e) for e in bad.values()]
    lines.insert(2, '{"id": "broken", "video": ')  # a bad JSON line: line 3
    lines.insert(4, json.dumps(good[0]))  # the same id again: line 5
    path.write_text("\n".join(lines) + "\n")
    for sub in ("videos", "boxes", "frames"):  # paths are relative to the manifest's folder
        (tmp_path / sub).symlink_to(collection / sub)
    # the first keyframe rule: the edge video's widened cube box (800 px) moves too little,
    # relative to its size, to show the cube held; this test is about lines, not evidence
    config = dataclasses.replace(CONFIG, keyframe_rule=OVERLAP)
    dom = _domain(collection)
    report = bd.build(
        manifest.listing(path, dom.pddl), tmp_path / "out", dom, config, progress=False
    )
    skipped = {v: r for r, ids in report["skipped"].items() for v in ids}
    details = report["details"]
    assert skipped["manifest.jsonl:3"] == "malformed_line"
    assert (
        f"{path}:3:" in details["manifest.jsonl:3"]
        and "malformed JSON" in details["manifest.jsonl:3"]
    )
    assert skipped["manifest.jsonl:5"] == "malformed_line"
    assert "already used on line 1" in details["manifest.jsonl:5"]
    assert skipped["missing"] == "missing_file" and "nowhere.webm" in details["missing"]
    assert skipped["fly"] == "not_in_domain" and "unknown action 'fly'" in details["fly"]
    assert skipped["table"] == "not_in_domain" and "unknown object 'table'" in details["table"]
    assert skipped["ghost"] == "object_without_boxes"
    assert "'bowl'" in details["ghost"] and "'bowl-9'" in details["ghost"]
    short_line = next(k for k, r in skipped.items() if k.startswith("manifest.jsonl:") and
                      "too short" in details[k])  # fmt: skip
    assert "$.boxes" in details[short_line] and "x1, y1, x2, y2" in details[short_line]
    assert skipped["flipped"] == "malformed_line" and "x2 < x1" in details["flipped"]
    assert skipped["no_side_file"] == "no_boxes" and "nothing.json" in details["no_side_file"]
    assert skipped["twin"] == "malformed_line" and "all map to track 'cube-1'" in details["twin"]
    for vid in ("fly", "table", "ghost", "flipped", "no_side_file", "missing", "twin"):
        n = 1 + [json.loads(x).get("id") if x.startswith("{") and x.endswith("}") else None
                 for x in lines].index(vid)  # fmt: skip
        assert f"{path}:{n}" in details[vid], (vid, details[vid])
    # nothing else is lost: every good line and the clipped one are written
    written = {v for ids in report["written"].values() for v in ids}
    assert written == {e["id"] for e in good} | {"edge"}
    assert report["counts"]["videos"] == len(lines)
    # boxes past the frame edge are clipped, as for 20BN
    split = next(s for s, ids in report["written"].items() if "edge" in ids)
    ex = next(e for e in records.open_split(tmp_path / "out", split) if e["id"] == "edge")
    cube = list(ex["objects"]).index("cube")
    tops = {b["cube-1"][1] for b in inline["boxes"].values() if "cube-1" in b}
    clipped = 0
    for phase in ("pre", "post"):
        for q, jpeg in enumerate(ex[f"{phase}_frames"]):
            h, w = images.decode_jpeg(jpeg).shape[:2]
            box = ex[f"{phase}_boxes"][q, cube]
            assert ex[f"{phase}_present"][q, cube]
            assert box[0] == 0 and box[2] == w and box[3] == h
            assert any(abs(float(box[1]) - y) < 1e-4 for y in tops)
            clipped += 1
    assert clipped == len(ex["pre_frames"]) + len(ex["post_frames"])


def test_a_malformed_manifest_is_reported_by_the_command_line(collection, tmp_path, capsys):
    path = tmp_path / "m.jsonl"
    path.write_text('{"id": "a"}\n{"id": 3, "video": "v", "call": "x", "boxes": {}}\n')
    rc = build_shards.main(
        ["--manifest", str(path), "--domain", str(collection / "domain.pddl"), "--problem",
         str(collection / "problem.pddl"), "--volatile", "visible", "--out",
         str(tmp_path / "o"), "--no-progress"]
    )  # fmt: skip
    assert rc == 0
    report = json.loads((tmp_path / "o" / stages.REPORT_FILE).read_text())
    assert report["skipped"]["malformed_line"] == ["m.jsonl:1", "m.jsonl:2"]
    first, second = report["details"]["m.jsonl:1"], report["details"]["m.jsonl:2"]
    assert f"{path}:1: at $: 'video' is a required property (expected: a video file" in first
    assert f"{path}:2: at $.id: 3 is not of type 'string'" in second
    assert "malformed_line 2" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        build_shards.parse_args(["--manifest", str(path), "--out", str(tmp_path / "o2")])


def test_given_action_boundaries_choose_the_keyframes():
    frames = np.arange(10)
    ok = np.ones(10, bool)
    pre, post = select_in_span(ok, ok, frames, (3, 6), k=3)
    assert pre.tolist() == [0, 1, 2] and post.tolist() == [7, 8, 9]
    pre_ok = ok.copy()
    pre_ok[:3] = False  # frames the pre label's box literals contradict stay out
    pre, _ = select_in_span(pre_ok, ok, frames, (3, 6), k=3)
    assert pre.tolist() == [3]
    assert select_in_span(ok, ok, frames, (3, 10), k=2) is None  # nothing after the end


def test_a_manifest_build_on_beam_equals_the_local_build(collection, tmp_path):
    pytest.importorskip(
        "apache_beam", reason="Apache Beam is not installed: pip install -e '.[beam]'"
    )
    from test_build_shards import _assert_same_records

    path = collection / "manifest.jsonl"
    dom = _domain(collection)
    local = bd.build(manifest.listing(path, dom.pddl), tmp_path / "local", dom, CONFIG,
                     progress=False)  # fmt: skip
    report = bd.build(
        manifest.listing(path, dom.pddl), tmp_path / "beam", dom, CONFIG,
        bd.Runner("direct", ("--direct_running_mode=in_memory",)), progress=False,
    )  # fmt: skip
    assert report["timing"]["workers"] == "beam:direct"
    for key in ("written", "skipped", "details", "counts", "keyframes"):
        assert report[key] == local[key], key
    assert report["keyframes"]["total"]["videos"] == 5  # every video audited, on Beam too
    assert sum(len(v) for v in report["written"].values()) == 5
    _assert_same_records(tmp_path / "beam", tmp_path / "local")


def _link_media(collection: Path, root: Path) -> None:
    for sub in ("videos", "boxes", "frames"):  # paths are relative to the manifest's folder
        (root / sub).symlink_to(collection / sub)


def test_a_bom_and_a_line_of_invalid_utf8_cost_only_that_line(collection, tmp_path):
    good = (collection / "manifest.jsonl").read_bytes().split(b"\n")
    good = [x for x in good if x.strip()]
    bad = good[1].replace(b'"put-down', b'"put-\xff-down')  # one byte that is not UTF-8
    path = tmp_path / "manifest.jsonl"
    path.write_bytes(b"\xef\xbb\xbf" + b"\n".join([good[0], bad, *good[2:]]) + b"\n")
    _link_media(collection, tmp_path)
    dom = _domain(collection)
    report = bd.build(
        manifest.listing(path, dom.pddl), tmp_path / "out", dom, CONFIG, progress=False
    )
    assert report["skipped"]["malformed_line"] == ["manifest.jsonl:2"]
    detail = report["details"]["manifest.jsonl:2"]
    assert detail.startswith(f"{path}:2: not valid UTF-8") and "0xff" in detail
    written = {v for ids in report["written"].values() for v in ids}
    expected = {json.loads(x)["id"] for x in good} - {json.loads(good[1])["id"]}
    assert written == expected  # line 1 (after the BOM) and every other line are built


def test_values_past_any_limit_cost_only_their_line(collection, tmp_path):
    """Nesting the JSON reader cannot follow, in a line or in a side file, and numbers no
    field can hold: each is its line's error, every other line is read."""
    good = _lines(collection)
    inline = next(e for e in good if isinstance(e["boxes"], dict))
    side = next(e for e in good if isinstance(e["boxes"], str))
    deep = "[" * 10_000 + "]" * 10_000
    (tmp_path / "deep.json").write_text('{"0": {"hand": ' + deep + "}}")
    bad = [
        json.dumps({**inline, "id": "deep"})[:-1] + f', "x": {deep}}}',
        json.dumps({**side, "id": "deep_side", "boxes": "deep.json"}),
        json.dumps({**inline, "id": "digits"})[:-1] + ', "action_id": ' + "7" * 5000 + "}",
        json.dumps({**inline, "id": "far", "boxes": {"99999999999": inline["boxes"]["0"]}}),
        json.dumps({**inline, "id": "big_id", "action_id": 2**40}),
        json.dumps({**inline, "id": [0] * 10_000}),  # the schema's message quotes it: cut
    ]
    path = tmp_path / "manifest.jsonl"
    path.write_text("\n".join(bad + [json.dumps(e) for e in good]) + "\n")
    _link_media(collection, tmp_path)
    got = manifest.listing(path, _domain(collection).pddl)
    assert [c.id for c in got.candidates] == [e["id"] for e in good]
    keys = ["manifest.jsonl:1", "deep_side", "manifest.jsonl:3", "far", "manifest.jsonl:5",
            "manifest.jsonl:6"]  # fmt: skip
    assert sorted(got.skipped["malformed_line"]) == sorted(keys)
    for n, key in enumerate(keys, 1):
        assert got.details[key].startswith(f"{path}:{n}"), got.details[key]
    assert "nested more than" in got.details["manifest.jsonl:1"]
    assert f"{tmp_path / 'deep.json'}: a value nested more than" in got.details["deep_side"]
    assert "an integer of 5000 digits" in got.details["manifest.jsonl:3"]
    assert "frame 99999999999 (expected a frame index below 2**31)" in got.details["far"]
    assert "$.action_id" in got.details["manifest.jsonl:5"]
    long_id = got.details["manifest.jsonl:6"]
    assert "at $.id: [0, 0" in long_id and " ... " in long_id and len(long_id) < 600


def test_a_side_file_shared_by_many_lines_is_read_and_checked_once(
    collection, tmp_path, monkeypatch
):
    side = next(e for e in _lines(collection) if isinstance(e["boxes"], str))
    frames = json.loads((collection / side["boxes"]).read_text())
    first = min(frames, key=int)
    (tmp_path / "flipped.json").write_text(json.dumps({**frames, first: {"hand": [30, 2, 10, 40]}}))
    lines = [{**side, "id": f"v{i}"} for i in range(6)]
    lines += [{**side, "id": f"bad{i}", "boxes": "flipped.json"} for i in range(3)]
    path = tmp_path / "manifest.jsonl"
    path.write_text("".join(json.dumps(e) + "\n" for e in lines))
    _link_media(collection, tmp_path)
    frames_validator = manifest._validators()[1]
    checked = []
    real = manifest._schema_error

    def counting(validator, value):
        if validator is frames_validator:
            checked.append(value)
        return real(validator, value)

    monkeypatch.setattr(manifest, "_schema_error", counting)
    got = manifest.listing(path, _domain(collection).pddl)
    assert len(checked) == 2  # one check per file, not per line
    assert [c.id for c in got.candidates] == [f"v{i}" for i in range(6)]
    first_boxes = got.candidates[0].boxes
    for c in got.candidates:  # every line gets the file's boxes
        np.testing.assert_array_equal(c.boxes.boxes, first_boxes.boxes)
        np.testing.assert_array_equal(c.boxes.present, first_boxes.present)
    assert got.skipped["malformed_line"] == ["bad0", "bad1", "bad2"]
    for n in range(3):  # each line that names the bad file is skipped with its own place
        detail = got.details[f"bad{n}"]
        assert detail.startswith(f"{path}:{7 + n} (id 'bad{n}'): ") and "x2 < x1" in detail


def test_video_defects_name_the_manifest_line(collection, tmp_path):
    lines = _lines(collection)
    ex0 = next(e for e in lines if e["id"] == "ex000")
    video = collection / ex0["video"]
    data = video.read_bytes()
    (tmp_path / "cut.webm").write_bytes(data[: len(data) // 2])
    (tmp_path / "empty.webm").write_bytes(b"")
    last = max(ex0["boxes"], key=int)
    renamed = {
        t: {
            {"cube-1": "cube", "bowl-1": "bowl"}.get(k, k): b
            for k, b in fb.items()
            if k != "cube-1"
        }
        for t, fb in ex0["boxes"].items()
    }  # no "objects": tracks are object names, and the cube has no box anywhere
    entries = [
        {**ex0, "id": "past", "boxes": {**ex0["boxes"], "40": ex0["boxes"][last]}},
        # frame 40 shows only a track no object maps to: no keyframe would ever need it
        {**ex0, "id": "past_unused", "boxes": {**ex0["boxes"], "40": {"lamp": [0, 0, 9, 9]}}},
        {**ex0, "id": "cut", "video": "cut.webm"},
        {**ex0, "id": "empty", "video": "empty.webm"},
        {k: v for k, v in {**ex0, "id": "nocube", "boxes": renamed}.items() if k != "objects"},
    ]
    path = tmp_path / "manifest.jsonl"
    path.write_text("".join(json.dumps(e) + "\n" for e in entries))
    _link_media(collection, tmp_path)
    dom = _domain(collection)
    report = bd.build(
        manifest.listing(path, dom.pddl), tmp_path / "out", dom, CONFIG, progress=False
    )
    skipped = {v: r for r, ids in report["skipped"].items() for v in ids}
    assert skipped == {"past": "boxes_past_end", "past_unused": "boxes_past_end",
                       "cut": "corrupt_video", "empty": "corrupt_video",
                       "nocube": "no_usable_keyframes"}  # fmt: skip
    for n, vid in enumerate(("past", "past_unused", "cut", "empty", "nocube"), 1):
        assert report["details"][vid].startswith(f"{path}:{n} (id {vid!r}): "), report["details"]
    assert "no frame shows visible(cube) (pre label)" in report["details"]["nocube"]
    # a box on frame 40 of a 6-frame video: the annotations do not line up with the frames,
    # so the video is skipped whichever frames its keyframes would be
    last_frame = len(ex0["boxes"]) - 1
    for vid in ("past", "past_unused"):
        detail = report["details"][vid]
        assert f"frames 40 past the video's last frame {last_frame}" in detail
    assert report["counts"]["skipped_by_reason"]["boxes_past_end"] == 2
