"""make_sample writes SSv2 / Something-Else layouts whose scenes move as their templates say."""

from __future__ import annotations

import json
import re
from pathlib import Path

import av
import numpy as np
import pytest

from data_prep import make_sample as cli
from gp_jax.data.video import VideoError, read_frames
from gp_jax.envs.twentybn import sample as smp
from gp_jax.envs.twentybn import ssv2

CATS = {"hand", "0000", "0001", "0002"}


@pytest.fixture(scope="module")
def sample(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("sample")
    manifest = smp.make_sample(out, videos=12, defects=True, seed=3, seconds=1.0)
    return out, manifest


def _boxes(out: Path) -> dict[str, list]:
    data: dict[str, list] = {}
    for i in (1, 2):
        data.update(json.loads((out / "boxes" / f"bounding_box_smthsmth_part{i}.json").read_text()))
    return data


def test_label_files_have_the_ssv2_format(sample):
    out, manifest = sample
    labels = ssv2.read_labels(out / "labels")
    assert set(labels.files) == {"labels", "train", "validation", "test"}
    assert labels.files["labels"].name == "something-something-v2-labels.json"
    raw = json.loads(labels.files["labels"].read_text())
    assert all(isinstance(v, str) and v.isdigit() for v in raw.values())
    assert raw["Putting something into something"] == "106"
    test = json.loads(labels.files["test"].read_text())
    assert all(set(e) == {"id"} for e in test) and test
    for split in ("train", "validation"):
        for e in json.loads(labels.files[split].read_text()):
            assert set(e) == {"id", "label", "template", "placeholders"}
            assert len(e["placeholders"]) == ssv2.num_slots(e["template"])
            assert all(p in e["label"] for p in e["placeholders"])
            assert e["label"] == e["label"][0].lower() + e["label"][1:]
    listed = {e.id for s in labels.entries.values() for e in s}
    assert listed == set(manifest["videos"])


def test_short_naming_scheme(tmp_path):
    smp.make_sample(tmp_path, videos=3, seed=0, seconds=0.5, naming="short")
    names = {p.name for p in (tmp_path / "labels").iterdir()}
    assert names == {"labels.json", "train.json", "validation.json", "test.json"}
    assert ssv2.resolve_labels_dir(tmp_path) == tmp_path / "labels"
    assert ssv2.resolve_videos_dir(tmp_path) == tmp_path / "videos"


def test_videos_are_vp9_webm_at_12fps_240_high(sample):
    out, manifest = sample
    widths = set()
    for vid, v in manifest["videos"].items():
        path = out / "videos" / f"{vid}.webm"
        if v["defects"] in (["missing_file"], ["truncated_video"]):
            continue
        with av.open(str(path)) as c:
            st = c.streams.video[0]
            assert c.format.name.startswith("matroska")
            assert st.codec_context.name == "vp9"
            assert float(st.average_rate) == smp.FPS
            n = 0
            for frame in c.decode(st):
                assert (frame.height, frame.width) == (240, v["width"])
                n += 1
        assert n == manifest["num_frames"]
        widths.add(v["width"])
    assert widths <= {427, 320} and len(widths) == 2


def test_box_files_have_the_something_else_format(sample):
    out, manifest = sample
    boxes = _boxes(out)
    for vid, frames in boxes.items():
        v = manifest["videos"][vid]
        assert len(frames) == manifest["num_frames"]
        for j, f in enumerate(frames):
            assert re.fullmatch(rf"{vid}/\d{{4}}\.jpg", f["name"])
            assert int(f["name"][-8:-4]) == j + 1  # 1-based frame numbers
            assert f["gt_placeholders"] == v["placeholders"]
            assert f["nr_instances"] == len(f["labels"])
            for b in f["labels"]:
                assert b["standard_category"] in CATS
                assert set(b["box2d"]) == {"x1", "y1", "x2", "y2"}
                if b["standard_category"] == "hand":
                    assert b["gt_annotation"] == "object hand"
                else:
                    k = int(b["standard_category"])
                    assert b["gt_annotation"] == f"object {k}"
                    assert b["category"] == v["placeholders"][k]


def test_defects_are_present(sample):
    out, manifest = sample
    boxes = _boxes(out)
    classes = json.loads((out / "labels" / "something-something-v2-labels.json").read_text())
    by_defect = {d: vid for vid, v in manifest["videos"].items() for d in v["defects"]}
    assert set(by_defect) == set(smp.DEFECT_OUTCOMES)
    with pytest.raises(VideoError, match="truncated|decoding failed"):
        read_frames(out / "videos" / f"{by_defect['truncated_video']}.webm", [0, 5, 11])
    assert not (out / "videos" / f"{by_defect['missing_file']}.webm").exists()
    assert by_defect["no_boxes"] not in boxes
    unknown = manifest["videos"][by_defect["unknown_template"]]["template"]
    assert ssv2.template_key(unknown) not in classes
    hands = [
        sum(b["standard_category"] == "hand" for b in f["labels"])
        for f in boxes[by_defect["two_hands"]]
    ]
    assert max(hands) == 2
    has_a = [
        "0000" in {b["standard_category"] for b in f["labels"]}
        for f in boxes[by_defect["missing_object_boxes"]]
    ]
    gaps = [i for i in range(1, len(has_a) - 1) if has_a[i - 1] and not has_a[i] and has_a[i + 1]]
    assert gaps  # a's box missing in a frame between frames that have it
    w = manifest["videos"][by_defect["boxes_past_edge"]]["width"]
    x2 = [b["box2d"]["x2"] for f in boxes[by_defect["boxes_past_edge"]] for b in f["labels"]]
    assert max(x2) > w


def _render(template: str, n: int = 24) -> tuple[list[np.ndarray], list[dict]]:
    k = template.count("[")
    v = smp.SampleVideo("7", "train", template, list(smp.NOUNS[:k]), 427, [])
    return smp.render_video(v, n, np.random.default_rng(0))


def _box(rec: dict, cat: str) -> np.ndarray | None:
    for b in rec["labels"]:
        if b["standard_category"] == cat:
            d = b["box2d"]
            return np.array([d["x1"], d["y1"], d["x2"], d["y2"]])
    return None


def _disjoint(a, b) -> bool:
    return a[2] < b[0] or b[2] < a[0] or a[3] < b[1] or b[3] < a[1]


def _inside(a, b) -> bool:
    return a[0] >= b[0] and a[1] >= b[1] and a[2] <= b[2] and a[3] <= b[3]


def test_putting_into_carries_a_into_b():
    _, recs = _render("Putting [something] into [something]")
    first, last = recs[0], recs[-1]
    assert _disjoint(_box(first, "0000"), _box(first, "0001"))
    assert not _disjoint(_box(first, "hand"), _box(first, "0000"))  # held
    assert _inside(_box(last, "0000"), _box(last, "0001"))
    assert _disjoint(_box(last, "hand"), _box(last, "0000"))  # let go


def test_taking_out_is_the_reverse():
    _, recs = _render("Taking [something] out of [something]")
    assert _inside(_box(recs[0], "0000"), _box(recs[0], "0001"))
    assert _disjoint(_box(recs[-1], "0000"), _box(recs[-1], "0001"))
    assert not _disjoint(_box(recs[-1], "hand"), _box(recs[-1], "0000"))


@pytest.mark.parametrize("template,sign", [
    ("Pushing [something] from left to right", 1),
    ("Pushing [something] from right to left", -1),
])  # fmt: skip
def test_pushing_moves_a_the_named_way(template, sign):
    _, recs = _render(template)
    x0, x1 = (_box(r, "0000")[[0, 2]].mean() for r in (recs[0], recs[-1]))
    assert sign * (x1 - x0) > 0.2 * 427
    touching = [not _disjoint(_box(r, "hand"), _box(r, "0000")) for r in recs]
    assert not touching[0] and any(touching)


def test_covering_hides_a_under_b():
    _, recs = _render("Covering [something] with [something]")
    assert _box(recs[0], "0000") is not None and _box(recs[-1], "0000") is None
    last_a = [_box(r, "0000") for r in recs if _box(r, "0000") is not None][-1]
    assert _inside(last_a, _box(recs[-1], "0001")) or not _disjoint(last_a, _box(recs[-1], "0001"))


def test_uncovering_reveals_a():
    _, recs = _render("Uncovering [something]")
    assert _box(recs[0], "0000") is None and _box(recs[-1], "0000") is not None


def test_putting_on_the_table_brings_objects_into_view():
    _, recs = _render("Putting [something], [something] and [something] on the table")
    for cat in ("0000", "0001", "0002"):
        assert _box(recs[0], cat) is None or cat == "0000"
        assert _box(recs[-1], cat) is not None
    assert _box(recs[0], "0002") is None


def test_moving_apart_and_closer():
    _, apart = _render("Moving [something] and [something] away from each other")
    _, closer = _render("Moving [something] and [something] closer to each other")

    def gap(r):
        a, b = _box(r, "0000"), _box(r, "0001")
        return b[0] - a[2]

    assert gap(apart[-1]) > gap(apart[0]) + 100
    assert gap(closer[0]) > gap(closer[-1]) + 100


def test_boxes_cover_the_drawn_shapes():
    frames, recs = _render("Picking [something] up")
    for img, rec in zip(frames, recs, strict=True):
        x1, y1, x2, y2 = _box(rec, "hand")
        cx, cy = int((x1 + x2) / 2), int((y1 + y2) / 2)
        if 0 <= cx < 427 and 0 <= cy < 240:
            assert np.abs(img[cy, cx].astype(int) - (224, 172, 140)).max() <= 2


def test_every_template_has_its_real_class_id():
    real = {  # a few entries of the real something-something-v2-labels.json
        "Putting something into something": 106,
        "Covering something with something": 6,
        "Pushing something from left to right": 93,
        "Uncovering something": 171,
        "Putting something, something and something on the table": 120,
    }
    ours = {ssv2.template_key(t.template): t.class_id for t in smp.TEMPLATES}
    for k, v in real.items():
        assert ours[k] == v
    assert len(set(ours.values())) == len(ours)


def test_cli_writes_a_sample(tmp_path, capsys):
    assert cli.main(["--out", str(tmp_path), "--videos", "3", "--seconds", "0.5"]) == 0
    assert "wrote 3 videos" in capsys.readouterr().out
    assert len(list((tmp_path / "videos").glob("*.webm"))) == 3


def test_cli_refuses_too_few_videos_for_the_defects(tmp_path, capsys):
    assert cli.main(["--out", str(tmp_path), "--videos", "5", "--defects"]) == 2
    assert "videos must be >= 10" in capsys.readouterr().err


def test_pyav_is_a_core_dependency_and_no_document_asks_for_an_extra():
    """make_sample, make_example and every build decode videos: `pip install -e .` must
    bring PyAV, and no install line may send a user to the old `video` extra for it."""
    tomllib = pytest.importorskip("tomllib")
    root = Path(__file__).resolve().parents[1]
    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    assert any(re.fullmatch(r"av\s*(>=.*)?", d) for d in project["dependencies"])
    assert not project["optional-dependencies"].get("video")  # empty, kept as an alias
    for doc in ("README.md", "BUILD.md", "docs/design.md"):
        assert "[video]" not in (root / doc).read_text(), doc
