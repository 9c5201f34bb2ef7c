"""Frame-level labels from the annotations alone (`data_prep.export_labels`) against builds."""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from data_prep import export_labels
from gp_jax.data import build as bd
from gp_jax.data import build_stages as stages
from gp_jax.data import frame_labels as fl
from gp_jax.data import records
from gp_jax.envs import twentybn
from gp_jax.envs.twentybn import source, ssv2


def _export(sample: Path, out: Path, *extra: str, boxes: Path | None = None) -> int:
    return export_labels.main(
        ["--ssv2", str(sample), "--boxes", str(boxes or sample / "boxes"), "--out", str(out),
         "--frames-per-phase", "2", "--no-progress", *extra]
    )  # fmt: skip


def test_export_equals_the_records_labels_and_frame_indices_of_every_video(
    twentybn_data: Path, tmp_path: Path
) -> None:
    sample, out = twentybn_data.parent / "sample", tmp_path / "labels.jsonl.gz"
    assert _export(sample, out, "--videos", str(sample / "videos")) == 0
    header, lines = fl.read_labels(out)
    meta = records.read_metadata(twentybn_data)
    assert header["domain_hash"] == meta["domain_hash"]
    assert header["keyframe_rule"] == meta["keyframe_rule"]
    by_id = {line["id"]: line for line in lines}
    assert len(by_id) == len(lines)
    props = meta["propositions"]
    seen = set()
    for split in stages.SPLITS:
        for ex in records.open_split(twentybn_data, split):
            line = by_id[ex["id"]]
            seen.add(ex["id"])
            assert (line["split"], line["action"]) == (split, ex["action"])
            assert line["action_id"] == ex["action_id"]
            assert line["pre_frames"] == ex["pre_frame_index"].tolist()
            assert line["post_frames"] == ex["post_frame_index"].tolist()
            assert line["pre"] == fl.literal_names(props, ex["labels"][0])
            assert line["post"] == fl.literal_names(props, ex["labels"][1])
    assert seen == set(by_id) and seen
    report = json.loads(fl.report_path(out).read_text())
    built = json.loads((twentybn_data / stages.REPORT_FILE).read_text())
    assert report["skipped"] == built["skipped"]


def _hostile_sample(sample: Path, root: Path) -> tuple[Path, dict[str, str]]:
    """The sample's label and box files with one video per skip reason annotations decide
    (its videos linked, one more for a video whose boxes allow no keyframes)."""
    new = root / "sample"
    shutil.copytree(sample / "labels", new / "labels")
    shutil.copytree(sample / "boxes", new / "boxes")
    (new / "videos").mkdir()
    for v in (sample / "videos").iterdir():
        (new / "videos" / v.name).symlink_to(v)
    train_file = new / "labels" / "something-something-v2-train.json"
    train = json.loads(train_file.read_text())
    any_video = sorted((sample / "videos").iterdir())[0]
    (new / "videos" / "900001.webm").symlink_to(any_video)
    (new / "videos" / "900002.webm").symlink_to(any_video)
    push = {"template": "Pushing [something] from left to right", "placeholders": ["pen"]}
    train += [
        {"id": "../../900000", "label": "x", **push},  # a path, not an id
        {"id": "900001", "label": "x", **push},  # boxes without `a`: no keyframes
        {"id": "900002", "label": "x", **push},  # no boxes at all
        {"id": "900003", "label": "x", "template": "Juggling [something]", "placeholders": ["b"]},
    ]
    train_file.write_text(json.dumps(train))
    hand = {"box2d": {"x1": 1, "y1": 1, "x2": 9, "y2": 9}, "standard_category": "hand"}
    frames = [{"name": f"900001/{t + 1:04d}.jpg", "labels": [hand]} for t in range(6)]
    extra = {"900001": frames, "900004": frames}  # 900004: in no label file
    (new / "boxes" / "bounding_box_smthsmth_part3.json").write_text(json.dumps(extra))
    want = {"../../900000": "bad_record", "900001": "no_usable_keyframes",
            "900002": "no_boxes", "900003": "unknown_template", "900004": "not_in_labels"}  # fmt: skip
    return new, want


def test_export_skips_every_video_the_build_skips_with_its_reason_and_detail(
    twentybn_data: Path, tmp_path: Path
) -> None:
    sample, want = _hostile_sample(twentybn_data.parent / "sample", tmp_path)
    domain = twentybn.build_domain()
    listing = source.ssv2_listing(sample / "labels", sample / "videos", [sample / "boxes"], domain)
    built = bd.build(
        listing, tmp_path / "records", domain, bd.BuildConfig(frames_per_phase=2), progress=False
    )
    out = tmp_path / "labels.jsonl.gz"
    assert _export(sample, out, "--videos", str(sample / "videos")) == 0
    report = json.loads(fl.report_path(out).read_text())
    assert report["skipped"] == built["skipped"]
    assert report["details"] == built["details"]
    for vid, reason in want.items():
        assert vid in report["skipped"][reason]
    exported = {line["id"] for line in fl.read_labels(out)[1]}
    assert exported == {v for ids in built["written"].values() for v in ids}


def test_export_without_videos_lists_what_only_the_videos_tell(
    twentybn_data: Path, tmp_path: Path
) -> None:
    out = tmp_path / "labels.jsonl.gz"
    assert _export(twentybn_data.parent / "sample", out) == 0
    report = json.loads(fl.report_path(out).read_text())
    assert set(report["not_known"]) == {"missing_file", "corrupt_video", "boxes_past_end"}
    assert report["counts"]["skipped_by_reason"]["missing_file"] == 0


def _part(tmp_path: Path, data: bytes, name: str = "bounding_box_smthsmth_part1.json") -> Path:
    boxes = tmp_path / "boxes"
    boxes.mkdir(exist_ok=True)
    (boxes / name).write_bytes(data)
    return boxes


_VIDEO = json.dumps(
    {"1": [{"name": "1/0001.jpg", "labels": [{"standard_category": "hand",
                                              "box2d": {"x1": 0, "y1": 0, "x2": 5, "y2": 5}}]}]}
).encode()  # fmt: skip


@pytest.mark.parametrize(
    "name,data,says",
    [
        ("bounding_box_smthsmth_part1.json", b'{"1": [{"name": "\xff"}]}', "not UTF-8"),
        ("bounding_box_smthsmth_part1.json", b"\xef\xbb\xbf" + _VIDEO, "byte order mark"),
        ("bounding_box_smthsmth_part1.json", _VIDEO[:-7], "malformed JSON"),
        ("bounding_box_smthsmth_part1.json.gz", gzip.compress(_VIDEO)[:-9], "gzip"),
        ("bounding_box_smthsmth_part1.json.gz", _VIDEO, "gzip"),
    ],
    ids=["invalid-utf8", "bom", "truncated-json", "truncated-gzip", "not-gzip"],
)
def test_a_bad_box_file_is_one_error_line_naming_it(
    twentybn_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture, name: str, data: bytes,
    says: str,
) -> None:  # fmt: skip
    boxes = _part(tmp_path, data, name)
    out = tmp_path / "labels.jsonl.gz"
    assert _export(twentybn_data.parent / "sample", out, boxes=boxes) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {boxes / name}") and says in err[0]
    assert not out.exists()


def test_a_bad_label_file_is_one_error_line_naming_it(
    twentybn_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    sample = twentybn_data.parent / "sample"
    for data, says in ((b"\xef\xbb\xbf[]", "byte order mark"), (b'[{"id": "\xfe"}]', "UTF-8")):
        shutil.rmtree(tmp_path / "labels", ignore_errors=True)
        labels = shutil.copytree(sample / "labels", tmp_path / "labels")
        (labels / "something-something-v2-train.json").write_bytes(data)
        code = export_labels.main(["--labels", str(labels), "--boxes", str(sample / "boxes"),
                                   "--out", str(tmp_path / "x.jsonl.gz"), "--no-progress"])  # fmt: skip
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 1 and len(err) == 1 and says in err[0]
        assert "something-something-v2-train.json" in err[0]


def test_gzip_box_files_give_the_boxes_of_plain_ones(twentybn_data: Path, tmp_path: Path) -> None:
    plain = twentybn_data.parent / "sample" / "boxes"
    packed = tmp_path / "boxes"
    packed.mkdir()
    for p in plain.iterdir():
        (packed / (p.name + ".gz")).write_bytes(gzip.compress(p.read_bytes()))
    objects = twentybn.load_pddl().objects
    a, b = ssv2.read_boxes([plain], objects), ssv2.read_boxes([packed], objects)
    assert a.keys() == b.keys() and a
    for vid, vb in a.items():
        assert np.array_equal(vb.frames, b[vid].frames)
        assert np.array_equal(vb.boxes, b[vid].boxes)
