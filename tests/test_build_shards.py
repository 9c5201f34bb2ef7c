"""build_shards on `make_sample --defects` output, with a small domain written here.

The 20BN domain is not needed: the build takes any Pddl plus a template -> call function.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from data_prep import build_shards
from gp_jax.data import build as bd
from gp_jax.data import build_stages as stages
from gp_jax.data import images, records
from gp_jax.data import keyframes as kf
from gp_jax.data.keyframes import parse_proposition
from gp_jax.data.listing import sorted_ids
from gp_jax.data.video import read_frames
from gp_jax.envs.twentybn import source, ssv2
from gp_jax.envs.twentybn.sample import make_sample
from gp_jax.pddl import Pddl

DOMAIN = """
(define (domain toy)
  (:requirements :strips :typing :negative-preconditions)
  (:types obj)
  (:constants hand - obj)
  (:predicates (visible ?x - obj) (touching ?x - obj ?y - obj) (in ?x - obj ?y - obj))
  (:action put-into :parameters (?a - obj ?b - obj)
    :precondition (and (visible ?a) (visible ?b) (touching hand ?a) (not (in ?a ?b)))
    :effect (and (in ?a ?b) (not (touching hand ?a))))
  (:action take-out-of :parameters (?a - obj ?b - obj)
    :precondition (and (visible ?b) (in ?a ?b))
    :effect (and (not (in ?a ?b)) (touching hand ?a) (visible ?a)))
  (:action move :parameters (?a - obj)
    :precondition (and (visible ?a) (touching hand ?a)) :effect (and (visible ?a)))
  (:action move-two :parameters (?a - obj ?b - obj)
    :precondition (and (visible ?a) (visible ?b)) :effect (and (visible ?a) (visible ?b)))
  (:action place-by :parameters (?a - obj ?b - obj)
    :precondition (and (visible ?a) (visible ?b) (touching hand ?a))
    :effect (and (not (touching hand ?a))))
  (:action hidden-put :parameters (?a - obj ?b - obj)
    :precondition (and (not (visible ?a)) (visible ?b)) :effect (and (visible ?a)))
  (:action cover-with :parameters (?a - obj ?b - obj)
    :precondition (and (visible ?a) (visible ?b) (touching hand ?b))
    :effect (and (not (visible ?a)) (touching ?b ?a)))
  (:action uncover :parameters (?a - obj)
    :precondition (and (not (visible ?a))) :effect (and (visible ?a)))
  (:action put-on-table :parameters (?a - obj ?b - obj)
    :precondition (and (not (visible ?a)) (not (visible ?b)))
    :effect (and (visible ?a) (visible ?b)))
  (:action put-three :parameters (?a - obj ?b - obj ?c - obj)
    :precondition (and (not (visible ?c))) :effect (and (visible ?a) (visible ?b) (visible ?c))))
"""
PROBLEM = "(define (problem toy-p) (:domain toy) (:objects a b c - obj))"
TABLE = {
    "Putting [something] into [something]": "put-into",
    "Pretending to put [something] into [something]": "hidden-put",  # never usable
    "Taking [something] out of [something]": "take-out-of",
    "Pushing [something] from left to right": "move",
    "Pushing [something] from right to left": "move",
    "Putting [something] next to [something]": "place-by",
    "Putting [something] onto [something]": "place-by",
    "Covering [something] with [something]": "cover-with",
    "Uncovering [something]": "uncover",
    "Moving [something] and [something] away from each other": "move-two",
    "Moving [something] and [something] closer to each other": "move-two",
    "Putting [something] and [something] on the table": "put-on-table",
    "Putting [something], [something] and [something] on the table": "put-three",
    # "Picking [something] up" is left out: excluded_template
}


def call_for(record: dict) -> str | None:
    name = TABLE.get(record["template"])
    if name is None:
        return None
    return f"{name}({', '.join(('a', 'b', 'c')[: len(record['placeholders'])])})"


def toy_domain() -> bd.Domain:
    return bd.Domain(
        Pddl.from_text(DOMAIN, PROBLEM, volatile=("visible",), distinct_arguments=True),
        call_for,
        name="toy",
    )


CONFIG = bd.BuildConfig(frames_per_phase=3, videos_per_shard=3)


def _listing_of(sample: Path, domain: bd.Domain | None = None, with_boxes: bool = True):
    domain = domain or toy_domain()
    return source.ssv2_listing(sample / "labels", sample / "videos", [sample / "boxes"], domain,
                           with_boxes)  # fmt: skip


def _build(sample: Path, out, config: bd.BuildConfig = CONFIG, **kw) -> dict:
    return bd.build(_listing_of(sample), out, toy_domain(), config, progress=False, **kw)


@pytest.fixture(scope="module")
def sample(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sample")
    make_sample(out, videos=24, defects=True, seed=1, seconds=1.5)
    return out


@pytest.fixture(scope="module")
def built(sample, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("built")
    return out, _build(sample, out)


def _manifest(sample: Path) -> dict:
    return json.loads((sample / "sample_manifest.json").read_text())


def _listing(sample: Path) -> dict[str, dict]:
    out = {}
    for split in ("train", "validation"):
        for e in json.loads(
            (sample / "labels" / f"something-something-v2-{split}.json").read_text()
        ):
            out[e["id"]] = e
    return out


def _json_boxes(sample: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    for p in sorted((sample / "boxes").glob("*.json")):
        out.update(json.loads(p.read_text()))
    return out


def _assert_same_records(out: Path, expected: Path) -> None:
    """Every split holds the same examples, in order, equal in every field."""
    for split in ("train", "val", "test"):
        a = list(records.open_split(out, split))
        b = list(records.open_split(expected, split))
        assert [e["id"] for e in a] == [e["id"] for e in b], split
        for ea, eb in zip(a, b, strict=True):
            assert sorted(ea) == sorted(eb)
            for k in ea:
                if isinstance(ea[k], np.ndarray):
                    np.testing.assert_array_equal(ea[k], eb[k], err_msg=f"{ea['id']} {k}")
                else:
                    assert ea[k] == eb[k], (ea["id"], k)


def test_every_video_is_accounted_for_exactly_once(sample, built):
    _, report = built
    manifest = _manifest(sample)
    ids = [v for s in report["written"].values() for v in s]
    ids += [v for s in report["skipped"].values() for v in s]
    assert len(ids) == len(set(ids))
    assert set(ids) == set(manifest["videos"])
    assert report["counts"]["videos"] == len(manifest["videos"])
    on_disk = json.loads((built[0] / stages.REPORT_FILE).read_text())
    assert on_disk["written"] == report["written"] and on_disk["skipped"] == report["skipped"]


def test_defects_are_skipped_for_their_reason(sample, built):
    _, report = built
    manifest = _manifest(sample)
    reason_of = {v: r for r, ids in report["skipped"].items() for v in ids}
    for vid, reason in manifest["expected_skips"].items():
        assert reason_of.get(vid) == reason, (vid, reason, reason_of.get(vid))
    for vid, v in manifest["videos"].items():
        if v["split"] == "test":
            assert reason_of[vid] == "test_split_unlabelled"
        elif v["template"] == "Picking [something] up":
            assert reason_of[vid] == "excluded_template"
        elif v["template"].startswith("Pretending"):  # a is always in view: no pre frame
            assert reason_of[vid] == "no_usable_keyframes"
    assert {"excluded_template", "no_usable_keyframes"} <= set(reason_of.values())
    # defects that real data has and that must not cost the video
    written = {v for s in report["written"].values() for v in s}
    kept = [d for vid, v in manifest["videos"].items() for d in v["defects"] if vid in written]
    assert {"two_hands", "missing_object_boxes", "boxes_past_edge"} <= set(kept)
    assert "truncated" in report["details"][manifest_id(manifest, "truncated_video")]


def manifest_id(manifest: dict, defect: str) -> str:
    return next(v for v, m in manifest["videos"].items() if defect in m["defects"])


def test_splits_follow_the_paper(sample, built):
    _, report = built
    manifest = _manifest(sample)
    written = report["written"]
    assert all(manifest["videos"][v]["split"] == "validation" for v in written["test"])
    assert all(manifest["videos"][v]["split"] == "train" for v in written["train"] + written["val"])
    n_train = len(written["train"]) + len(written["val"])
    # 15% of the eligible official-train videos (decided before decoding) go to val
    assert abs(len(written["val"]) - 0.15 * n_train) <= 1.5


def _frame_matches(json_frame: dict, objects, boxes, present, w: int, h: int) -> bool:
    cat = {v: k for k, v in ssv2.DEFAULT_CATEGORIES.items()}
    exp_boxes = np.zeros((len(objects), 4), np.float32)
    exp_present = np.zeros(len(objects), bool)
    for i, o in enumerate(objects):
        bs = [b for b in json_frame["labels"] if b["standard_category"] == cat[o]]
        if bs:  # two hands: their union
            x1, y1 = min(b["box2d"]["x1"] for b in bs), min(b["box2d"]["y1"] for b in bs)
            x2, y2 = max(b["box2d"]["x2"] for b in bs), max(b["box2d"]["y2"] for b in bs)
            exp_boxes[i] = [
                np.clip(x1, 0, w),
                np.clip(y1, 0, h),
                np.clip(x2, 0, w),
                np.clip(y2, 0, h),
            ]
            exp_present[i] = True
    return bool((exp_present == present).all() and np.allclose(exp_boxes, boxes, atol=1e-3))


def _lit_ok(props, phase_label, objects, boxes, present) -> bool:
    """Independent check of the box-decidable literals on one frame."""
    col = {o: i for i, o in enumerate(objects)}
    for n, prop in enumerate(props):
        name, args = parse_proposition(prop)
        if name == "visible":
            if phase_label[0, n] and not present[col[args[0]]]:
                return False
            if phase_label[1, n] and present[col[args[0]]]:
                return False
        if name == "touching" and phase_label[0, n]:
            x, y = col[args[0]], col[args[1]]
            if present[x] and present[y]:
                bx, by = boxes[x], boxes[y]
                if bx[2] < by[0] or by[2] < bx[0] or bx[3] < by[1] or by[3] < bx[1]:
                    return False
    return True


def test_records_agree_with_json_labels_and_literals(sample, built):
    out, report = built
    listing = _listing(sample)
    json_boxes = _json_boxes(sample)
    classes = json.loads((sample / "labels" / "something-something-v2-labels.json").read_text())
    dom = toy_domain()
    meta = records.read_metadata(out)
    assert meta["propositions"] == list(dom.pddl.propositions)
    assert meta["objects"] == ["hand", "a", "b", "c"]
    assert meta["predicates"] == ["visible", "touching", "in"]
    assert meta["domain_hash"] == dom.pddl.hash
    assert meta["label_rule"] == report["label_rule"] == dom.pddl.label_rule
    assert meta["label_rule"]["frame"] in ("stated", "closure")
    assert meta["keyframe_rule"] == CONFIG.keyframe_rule.to_json()
    assert meta["keyframe_rule"]["name"] == "contact"
    kfr = report["keyframes"]
    # from the boxes alone: a video whose frames then fail to decode is picked, not written
    assert kfr["total"]["picked"] == kfr["total"]["satisfied"]
    assert kfr["total"]["picked"] >= sum(len(v) for v in report["written"].values())
    for split, ids in report["written"].items():
        calls = [call_for(listing[v]) for v in ids]
        assert meta["action_counts"][split] == {c: calls.count(c) for c in set(calls)}
    checked = 0
    for split in ("train", "val", "test"):
        src = records.open_split(out, split)
        assert sorted(e["id"] for e in src) == sorted(report["written"][split])
        for ex in src:
            entry = listing[ex["id"]]
            call = call_for(entry)
            assert ex["action"] == call
            assert int(ex["action_id"]) == int(classes[ssv2.template_key(entry["template"])])
            np.testing.assert_array_equal(ex["labels"], dom.pddl.partial_states(call))
            video = sample / "videos" / f"{ex['id']}.webm"
            frames_json = json_boxes[ex["id"]]
            for j, phase in enumerate(("pre", "post")):
                k = len(ex[f"{phase}_frames"])
                assert 1 <= k <= CONFIG.frames_per_phase
                for q in range(k):
                    img = images.decode_jpeg(ex[f"{phase}_frames"][q])
                    h, w = img.shape[:2]
                    b, p = ex[f"{phase}_boxes"][q], ex[f"{phase}_present"][q]
                    assert (b[p] >= 0).all() and (b[p][:, 0::2] <= w).all()
                    assert _lit_ok(dom.pddl.propositions, ex["labels"][j], ex["objects"], b, p)
                    # the keyframe is a frame of the video whose boxes it carries
                    cands = [
                        int(f["name"].split("/")[1][:4]) - 1
                        for f in frames_json
                        if _frame_matches(f, ex["objects"], b, p, w, h)
                    ]
                    assert cands, (ex["id"], phase, q)
                    # the record names its source frame: one whose boxes match
                    assert int(ex[f"{phase}_frame_index"][q]) in cands, (ex["id"], phase, q)
                    decoded, _ = read_frames(video, cands)
                    err = [np.abs(decoded[t].astype(float) - img).mean() for t in cands]
                    assert min(err) < 4.0
                    checked += 1
    assert checked >= 10


def test_resume_after_interruption_gives_the_same_dataset(sample, built, tmp_path, monkeypatch):
    out_full, report_full = built
    out = tmp_path / "resumed"
    calls = {"n": 0}
    real = bd.process_video

    def interrupted(task):
        calls["n"] += 1
        if calls["n"] == 5:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(bd, "process_video", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _build(sample, out)
    monkeypatch.setattr(bd, "process_video", real)
    done_before = {p.name for _, ps in records.list_parts(out).items() for _, p in ps}
    assert done_before and not (out / "dataset_info.json").exists()
    with pytest.raises(bd.BuildError, match="--resume"):
        _build(sample, out)
    report = _build(sample, out, resume=True)
    assert report["written"] == report_full["written"]
    assert report["skipped"] == report_full["skipped"]
    assert 0 < report["counts"]["processed_this_run"] < report_full["counts"]["processed_this_run"]
    _assert_same_records(out, out_full)
    # resuming a finished build redoes nothing and duplicates nothing
    again = _build(sample, out, resume=True)
    assert again["counts"]["processed_this_run"] == 0
    assert again["written"] == report_full["written"]
    with pytest.raises(bd.BuildError, match="frames_per_phase"):
        _build(sample, out, bd.BuildConfig(frames_per_phase=2, videos_per_shard=3), resume=True)


_CLI_WITH_TOY_DOMAIN = (
    "import sys; sys.path[:0] = sys.argv[1:3]; import test_build_shards as t; "
    "from data_prep import build_shards; "
    "sys.exit(build_shards.main(sys.argv[3:], domain=t.toy_domain()))"
)


def test_sigkill_then_resume_gives_the_same_dataset(sample, built, tmp_path):
    out_full, report_full = built
    out = tmp_path / "killed"
    here = Path(__file__).resolve().parent
    args = ["--ssv2", str(sample), "--boxes", str(sample / "boxes"), "--out", str(out),
            "--frames-per-phase", str(CONFIG.frames_per_phase),
            "--videos-per-shard", str(CONFIG.videos_per_shard), "--no-progress"]  # fmt: skip
    cmd = [sys.executable, "-c", _CLI_WITH_TOY_DOMAIN, str(here), str(here.parent), *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    parts = out / records.PARTS_DIR
    while not list(parts.glob("*.json")) and proc.poll() is None:  # the first chunk is done
        assert time.monotonic() < deadline
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    _, err = proc.communicate()
    assert proc.returncode == -signal.SIGKILL, err.decode()[-2000:]
    done_before = len(list(parts.glob("*.json")))
    assert done_before > 0 and not (out / "dataset_info.json").exists()
    assert build_shards.main([*args, "--resume"], domain=toy_domain()) == 0
    assert len(list(parts.glob("*.json"))) > done_before  # the kill came mid-build
    report = json.loads((out / stages.REPORT_FILE).read_text())
    assert report["written"] == report_full["written"]
    assert report["skipped"] == report_full["skipped"]
    assert report["details"] == report_full["details"]
    assert 0 < report["counts"]["processed_this_run"] < report_full["counts"]["processed_this_run"]
    _assert_same_records(out, out_full)


def test_workers_give_the_same_dataset(sample, built, tmp_path):
    out_full, report_full = built
    cfg = bd.BuildConfig(frames_per_phase=3, videos_per_shard=3, workers=2)
    report = _build(sample, tmp_path / "w2", cfg)
    assert report["written"] == report_full["written"]
    a = list(records.open_split(tmp_path / "w2", "train"))
    b = list(records.open_split(out_full, "train"))
    assert [e["pre_frames"] for e in a] == [e["pre_frames"] for e in b]


def test_malformed_json_stops_with_file_and_position(sample, tmp_path, capsys):
    bad = tmp_path / "bad"
    shutil.copytree(sample, bad)
    part = bad / "boxes" / "bounding_box_smthsmth_part2.json"
    lines = json.dumps(json.loads(part.read_text()), indent=1).split("\n")
    col = len(lines[6]) + 2
    lines[6] += " oops"  # line 7: a value followed by garbage
    part.write_text("\n".join(lines))
    with pytest.raises(ssv2.Ssv2FormatError, match=rf"part2\.json:7:{col} \(char \d+\): malformed"):
        _build(bad, tmp_path / "out")
    rc = build_shards.main(
        ["--ssv2", str(bad), "--boxes", str(bad / "boxes"), "--out", str(tmp_path / "o2"),
         "--no-progress"],
        domain=toy_domain(),
    )  # fmt: skip
    assert rc == 1
    assert f"part2.json:7:{col}" in capsys.readouterr().err


def test_an_output_path_through_a_file_is_one_error_line_and_the_file_is_kept(
    sample, tmp_path, capsys
):
    blocker = tmp_path / "records"
    blocker.write_text("not a build")
    src = ["--ssv2", str(sample), "--boxes", str(sample / "boxes"), "--no-progress"]
    for flags in (["--out", str(blocker)], ["--out", str(blocker / "sub")],
                  ["--write-manifest", str(blocker / "m.jsonl")]):  # fmt: skip
        assert build_shards.main(src + flags, domain=toy_domain()) == 1, flags
        err = capsys.readouterr().err
        assert err.startswith("error: ") and len(err.splitlines()) == 1, err
        assert str(blocker) in err
    assert blocker.read_text() == "not a build"


def test_cli_finds_layouts_and_short_label_names(tmp_path, capsys):
    root = tmp_path / "ssv2"
    make_sample(root, videos=4, seed=5, seconds=1.0, naming="short")
    (root / "videos").rename(root / "20bn-something-something-v2")
    for f in (root / "labels").iterdir():
        f.rename(root / f.name)
    rc = build_shards.main(
        ["--ssv2", str(root), "--boxes", str(root / "boxes" / "bounding_box_smthsmth_part1.json"),
         str(root / "boxes" / "bounding_box_smthsmth_part2.json"), "--out", str(tmp_path / "o"),
         "--frames-per-phase", "1", "--no-progress", "--limit", "2"],
        domain=toy_domain(),
    )  # fmt: skip
    assert rc == 0
    printed = capsys.readouterr().out
    assert "videos: 4" in printed
    report = json.loads((tmp_path / "o" / stages.REPORT_FILE).read_text())
    assert sum(len(v) for v in report["written"].values()) <= 2
    for split in report["written"]:
        for ex in records.open_split(tmp_path / "o", split):
            assert len(ex["pre_frames"]) == 1 and len(ex["post_frames"]) == 1


def test_pipeline_batches_built_records(built):
    from gp_jax.data import pipeline

    out, report = built
    src = records.open_split(out, "train")
    cfg = pipeline.PipelineConfig(batch_size=4, height=240, width=432, target_height=240)
    batch = next(iter(pipeline.epoch_batches(src, 0, cfg)))
    assert batch["images"].shape == (4, 2, 240, 432, 3)
    n = len(toy_domain().pddl.propositions)
    assert batch["labels"].shape == (4, 2, 2, n)
    assert batch["boxes"][..., 0::2].max() <= 432


def test_records_the_table_rejects_are_skipped_with_the_reason(sample, tmp_path):
    def strict(record: dict) -> str | None:
        if record["template"].startswith("Pushing"):
            raise ValueError("pushing is not allowed here")
        return call_for(record)

    dom = toy_domain()
    dom.call_for = strict
    report = bd.build(
        _listing_of(sample, dom), tmp_path / "o", dom, bd.BuildConfig(frames_per_phase=1, limit=2),
        progress=False,
    )  # fmt: skip
    videos = _manifest(sample)["videos"]
    pushing = {
        v for v, m in videos.items() if m["template"].startswith("Pushing") and m["split"] != "test"
    }
    assert pushing and set(report["skipped"]["bad_record"]) == pushing
    assert all("not allowed" in report["details"][v] for v in pushing)
    ids = [v for s in report["written"].values() for v in s]
    ids += [v for s in report["skipped"].values() for v in s]
    assert sorted(ids) == sorted(videos) and len(ids) == len(set(ids))
    assert len(report["skipped"]["over_limit"]) > 0


def test_a_video_listed_twice_is_accounted_for_once(sample, tmp_path):
    dup = tmp_path / "dup"
    shutil.copytree(sample, dup)
    train = dup / "labels" / "something-something-v2-train.json"
    val = dup / "labels" / "something-something-v2-validation.json"
    entries = json.loads(train.read_text())
    val.write_text(json.dumps(json.loads(val.read_text()) + entries[:1]))
    report = _build(dup, tmp_path / "o", bd.BuildConfig(frames_per_phase=1, limit=1))
    ids = [v for s in report["written"].values() for v in s]
    ids += [v for s in report["skipped"].values() for v in s]
    assert len(ids) == len(set(ids)) == len(_manifest(sample)["videos"])
    assert report["counts"]["duplicate_listings"] == 1


def test_videos_with_boxes_past_their_end_are_skipped_as_misaligned(sample, built, tmp_path):
    extra = tmp_path / "extra"
    shutil.copytree(sample, extra)
    n = _manifest(sample)["num_frames"]
    part = extra / "boxes" / "bounding_box_smthsmth_part1.json"
    data = json.loads(part.read_text())
    written = {v for ids in built[1]["written"].values() for v in ids}
    vids = [v for v in data if v in written]
    for vid in vids:  # annotations for 4 frames the videos do not have
        last = data[vid][-1]
        data[vid] += [{**last, "name": f"{vid}/{j + 1:04d}.jpg"} for j in range(n, n + 4)]
    part.write_text(json.dumps(data))
    report = _build(extra, tmp_path / "o", bd.BuildConfig(frames_per_phase=2))
    assert vids and report["skipped"]["boxes_past_end"] == sorted_ids(vids)
    for vid in vids:  # each named, with the frames its video lacks
        detail = report["details"][vid]
        assert (
            f"frames {n}, {n + 1}, {n + 2}, {n + 3} past the video's last frame {n - 1}" in detail
        )
    # the other videos are built as before
    assert {v for ids in report["written"].values() for v in ids} == written - set(vids)


def _beam_build(sample: Path, out: Path, **kw) -> dict:
    pytest.importorskip(
        "apache_beam", reason="Apache Beam is not installed: pip install -e '.[beam]'"
    )
    runner = bd.Runner(
        "direct", ("--direct_running_mode=multi_processing", "--direct_num_workers=2")
    )
    listing = _listing_of(sample, with_boxes=False)
    return bd.build(listing, out, toy_domain(), CONFIG, runner, progress=False, **kw)


def test_a_direct_runner_build_equals_the_local_build(sample, built, tmp_path):
    out_local, report_local = built
    out = tmp_path / "beam"
    report = _beam_build(sample, out)
    assert report["timing"]["workers"] == "beam:direct"
    assert not (out / "beam_tasks").exists()  # the driver's task files are gone
    for key in ("written", "skipped", "details", "counts", "keyframes"):
        assert report[key] == report_local[key], key
    # the keyframe audit too, though the driver never holds the boxes (joined by workers)
    assert report["keyframes"]["total"]["videos"] > 0
    ids = [v for s in report["written"].values() for v in s]
    ids += [v for s in report["skipped"].values() for v in s]
    assert len(ids) == len(set(ids)) and set(ids) == set(_manifest(sample)["videos"])
    assert json.loads((out / stages.REPORT_FILE).read_text())["skipped"] == report_local["skipped"]
    assert records.read_metadata(out) == records.read_metadata(out_local)
    for split in ("train", "val", "test"):
        assert len(list(records.open_split(out, split))) == len(report_local["written"][split])
    _assert_same_records(out, out_local)
    # a rerun on the same output writes only the chunks that are missing
    victim = next(p for _, p in records.list_parts(out)["train"])
    victim.unlink()
    rc = build_shards.main(
        ["--ssv2", str(sample), "--boxes", str(sample / "boxes"), "--out", str(out), "--resume",
         "--frames-per-phase", str(CONFIG.frames_per_phase), "--no-progress",
         "--videos-per-shard", str(CONFIG.videos_per_shard), "--runner", "direct",
         "--direct_running_mode=multi_processing", "--direct_num_workers=2"],
        domain=toy_domain(),
    )  # fmt: skip
    assert rc == 0 and victim.is_file()
    again = json.loads((out / stages.REPORT_FILE).read_text())
    assert again["counts"]["processed_this_run"] == CONFIG.videos_per_shard
    assert again["written"] == report_local["written"]
    assert again["skipped"] == report_local["skipped"]


def test_beam_options_keep_the_runners_own_flags():
    pytest.importorskip(
        "apache_beam", reason="Apache Beam is not installed: pip install -e '.[beam]'"
    )
    from apache_beam.options.pipeline_options import DirectOptions, StandardOptions

    from gp_jax.data import beam_build

    given = beam_build.pipeline_options(bd.Runner("direct", ("--direct_num_workers=3",)), 5)
    assert given.view_as(DirectOptions).direct_num_workers == 3
    assert given.view_as(DirectOptions).direct_running_mode == "multi_processing"
    default = beam_build.pipeline_options(bd.Runner("direct"), workers=5)
    assert default.view_as(DirectOptions).direct_num_workers == 5
    flink = beam_build.pipeline_options(bd.Runner("flink", ("--flink_master=host:8081",)), 5)
    assert flink.view_as(StandardOptions).runner == "FlinkRunner"
    with pytest.raises(bd.BuildError, match="--runner must be one of"):
        beam_build.pipeline_options(bd.Runner("local"), workers=1)
    with pytest.raises(bd.BuildError, match="--runner must be one of"):
        bd.Runner("dask2")
    from apache_beam.runners.dask.dask_runner import DaskOptions

    dask = beam_build.pipeline_options(bd.Runner("dask", dask_address="tcp://h:8786"), 2)
    assert dask.view_as(DaskOptions).address == "tcp://h:8786"
    assert dask.view_as(DaskOptions).partition_size == 1  # one chunk per partition
    mine = beam_build.pipeline_options(bd.Runner("dask", ("--dask_npartitions=4",)), 2)
    assert mine.view_as(DaskOptions).npartitions == 4
    assert mine.view_as(DaskOptions).partition_size is None


def test_the_ssv2_sample_through_a_manifest_gives_the_same_records(sample, built, tmp_path):
    """The template map is 20BN's manifest builder: SSv2 written as a manifest and built
    from it gives the SSv2 build's records (ids, labels, frames, boxes) and skips."""
    from gp_jax.data import manifest

    out_ssv2, report_ssv2 = built
    path = tmp_path / "manifest.jsonl"
    rc = build_shards.main(
        ["--ssv2", str(sample), "--boxes", str(sample / "boxes"), "--write-manifest", str(path)],
        domain=toy_domain(),
    )
    assert rc == 0
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    listing = source.ssv2_listing(sample / "labels", sample / "videos", [sample / "boxes"],
                              toy_domain())  # fmt: skip
    assert [e["id"] for e in lines] == [c.id for c in listing.candidates]
    assert not set(manifest.schema()["required"]) - set(lines[0])
    out = tmp_path / "from_manifest"
    report = bd.build(manifest.listing(path, toy_domain().pddl), out, toy_domain(), CONFIG,
                      progress=False)  # fmt: skip
    assert report["written"] == report_ssv2["written"]
    _assert_same_records(out, out_ssv2)
    meta, meta_ssv2 = records.read_metadata(out), records.read_metadata(out_ssv2)
    assert meta.pop("source") == "manifest" and meta_ssv2.pop("source") == "ssv2+something-else"
    assert meta == meta_ssv2
    # what the manifest holds is skipped for the same reasons; SSv2's own skips stay out
    for reason in ("no_boxes", "missing_file", "corrupt_video", "no_usable_keyframes"):
        assert report["skipped"][reason] == report_ssv2["skipped"][reason], reason
    assert (
        not report["skipped"]["excluded_template"] and report_ssv2["skipped"]["excluded_template"]
    )


def test_a_dask_cluster_build_equals_the_local_build(sample, built, tmp_path):
    """Beam's Dask runner on a LocalCluster of 2 worker processes (not skipped: `dask` and
    `distributed` are in the [beam] and [test] extras)."""
    import psutil
    from dask.distributed import Client, LocalCluster, get_task_stream

    out_local, report_local = built
    out = tmp_path / "dask"
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        runner = bd.Runner("dask", dask_address=cluster.scheduler_address)
        listing = _listing_of(sample, with_boxes=False)
        with get_task_stream(client) as stream:
            report = bd.build(listing, out, toy_domain(), CONFIG, runner, progress=False)
        # both worker processes ran tasks of the pipeline
        assert len({t["worker"] for t in stream.data}) == 2
    assert report["timing"]["workers"] == "beam:dask"
    for key in ("written", "skipped", "details", "counts", "keyframes"):
        assert report[key] == report_local[key], key
    assert records.read_metadata(out) == records.read_metadata(out_local)
    _assert_same_records(out, out_local)
    # a rerun on its own cluster (--workers 2, no address) writes only the deleted shard
    parts = dict(records.list_parts(out)["train"])
    victim = parts.pop(1)
    victim.unlink()
    before = {p: p.stat().st_mtime_ns for p in parts.values()}
    children = {c.pid for c in psutil.Process().children(recursive=True)}
    rc = build_shards.main(
        ["--ssv2", str(sample), "--boxes", str(sample / "boxes"), "--out", str(out), "--resume",
         "--frames-per-phase", str(CONFIG.frames_per_phase), "--no-progress", "--workers", "2",
         "--videos-per-shard", str(CONFIG.videos_per_shard), "--runner", "dask"],
        domain=toy_domain(),
    )  # fmt: skip
    assert rc == 0 and victim.is_file()
    assert {p: p.stat().st_mtime_ns for p in parts.values()} == before
    again = json.loads((out / stages.REPORT_FILE).read_text())
    assert again["counts"]["processed_this_run"] == CONFIG.videos_per_shard
    for key in ("written", "skipped", "details"):
        assert again[key] == report_local[key], key
    _assert_same_records(out, out_local)
    # the command's own cluster is closed: no worker process of it is left
    assert {c.pid for c in psutil.Process().children(recursive=True)} <= children


def test_a_build_to_a_beam_filesystem_equals_the_local_build(sample, built, tmp_path):
    """Shards, summaries, metadata and report go through `FileSystems` to an in-memory
    filesystem under a test scheme; resume lists the shards there."""
    pytest.importorskip("apache_beam", reason="Apache Beam is not installed")
    import memory_fs

    out_local, report_local = built
    url = "memtest://bucket/records"
    memory_fs.FILES.clear()
    report = _build(sample, url)
    for key in ("written", "skipped", "details", "counts", "keyframes"):
        assert report[key] == report_local[key], key
    assert not Path("memtest:").exists()  # nothing went to a local path of that name

    def copy_out(dest: Path) -> None:  # what a user does before training: copy the records
        for path, data in memory_fs.FILES.items():
            local = dest / path[len(url) + 1 :]
            local.parent.mkdir(parents=True, exist_ok=True)
            local.write_bytes(data)

    copy = tmp_path / "copy"
    copy_out(copy)
    names = {str(p.relative_to(out_local)) for p in out_local.rglob("*") if p.is_file()}
    copied = {str(p.relative_to(copy)) for p in copy.rglob("*") if p.is_file()}
    assert copied == names
    assert records.read_metadata(copy) == records.read_metadata(out_local)
    _assert_same_records(copy, out_local)
    # resume on Beam (in this process, where the test filesystem lives) lists the shards on
    # the filesystem and writes only the deleted one, its task file there too
    victim = f"{url}/parts/train-00001.array_record"
    data_of_victim = memory_fs.FILES[victim]
    kept = {p: d for p, d in memory_fs.FILES.items() if "/parts/" in p and p != victim}
    del memory_fs.FILES[victim]
    runner = bd.Runner("direct", ("--direct_running_mode=in_memory",))
    again = bd.build(_listing_of(sample, with_boxes=False), url, toy_domain(), CONFIG, runner,
                     resume=True, progress=False)  # fmt: skip
    assert memory_fs.FILES[victim] == data_of_victim
    changed = sorted(p for p, d in kept.items() if memory_fs.FILES[p] != d)
    assert changed == [victim.replace(".array_record", ".json")]  # its summary, rewritten
    assert not [p for p in memory_fs.FILES if "/beam_tasks/" in p]
    assert again["counts"]["processed_this_run"] == CONFIG.videos_per_shard
    for key in ("written", "skipped", "details"):
        assert again[key] == report_local[key], key
    memory_fs.FILES.clear()


def test_the_first_keyframe_rule_by_name_picks_what_it_always_picked(sample, built, tmp_path):
    """`--keyframe-rule overlap` is the rule the build had before `contact`: its records hold
    the frames the first rule's definition picks (only contradictions count)."""
    config = dataclasses.replace(CONFIG, keyframe_rule=kf.OVERLAP)
    report = _build(sample, tmp_path / "overlap", config)
    assert records.read_metadata(tmp_path / "overlap")["keyframe_rule"] == {"name": "overlap"}
    dom = toy_domain()
    listing = source.ssv2_listing(sample / "labels", sample / "videos", [sample / "boxes"], dom)
    cands = {c.id: c for c in listing.candidates}
    checked = 0
    for split in ("train", "val", "test"):
        for ex in records.open_split(tmp_path / "overlap", split):
            c = cands[ex["id"]]
            lab = np.asarray(dom.pddl.partial_states(c.call), bool)
            ok = [
                kf.consistent_frames(
                    kf.box_literals(dom.pddl.propositions, lab[j], dom.pddl.objects),
                    c.boxes.boxes, c.boxes.present,
                )
                for j in (0, 1)
            ]  # fmt: skip
            pre, post = kf.select_keyframes(ok[0], ok[1], CONFIG.frames_per_phase)
            np.testing.assert_array_equal(ex["pre_frame_index"], c.boxes.frames[pre])
            np.testing.assert_array_equal(ex["post_frame_index"], c.boxes.frames[post])
            checked += 1
    assert checked >= 10 and report["counts"]["written"] >= checked


def test_a_truncated_shard_is_named_listed_and_repaired_by_resume(sample, built, tmp_path, capsys):
    import filecmp

    from data_prep import check_records

    out_full, _ = built
    out = tmp_path / "copy"
    shutil.copytree(out_full, out)
    parts = [p for ps in records.list_parts(out).values() for _, p in ps]
    for final in out.glob(f"{records.DATASET_NAME}-*"):  # links again, as the build made them
        part = next(p for p in parts if filecmp.cmp(p, final, shallow=False))
        final.unlink()
        os.link(part, final)
    assert check_records.main([str(out)]) == 0
    assert f"{len(parts)} shards checked, 0 broken" in capsys.readouterr().out
    shard = records.part_path(out, "train", 1)
    os.truncate(shard, shard.stat().st_size // 2)
    summary = json.loads(shard.with_suffix(".json").read_text())
    assert summary["written"]
    chunk = len(summary["written"]) + sum(len(v) for v in summary["skipped"].values())
    before = len(
        json.loads(records.part_path(out, "train", 0).with_suffix(".json").read_text())["written"]
    )
    with pytest.raises(records.RecordError) as err:  # its first record: refused on opening
        src = records.open_split(out, "train")
        for i in range(len(src)):
            src[i]
    message = str(err.value)
    assert message.startswith(f"{shard}: record 0 (example {before} of split 'train')")
    assert f"delete {shard}" in message and "--resume" in message
    # the check lists that shard, and only it
    assert check_records.main([str(out)]) == 1
    listed = [x for x in capsys.readouterr().out.splitlines() if x.startswith("broken: ")]
    assert len(listed) == 1 and listed[0].startswith(f"broken: {shard}: ")
    # the repair the message gives: delete the shard, resume; the dataset is whole again
    shard.unlink()
    report = _build(sample, out, resume=True)
    assert report["counts"]["processed_this_run"] == chunk
    _assert_same_records(out, out_full)
    assert check_records.main([str(out)]) == 0
    assert shard.read_bytes() == records.part_path(out_full, "train", 1).read_bytes()


def test_a_build_of_the_earlier_record_format_is_not_resumed(sample, built, tmp_path):
    """Its shards carry no domain hash: a resume would mix two record formats in one folder."""
    out = tmp_path / "old"
    shutil.copytree(built[0], out)
    cfg = out / stages.CONFIG_FILE
    fingerprint = json.loads(cfg.read_text())
    del fingerprint["record_format"]  # as the earlier version wrote it
    cfg.write_text(json.dumps(fingerprint))
    records.part_path(out, "train", 1).unlink()
    with pytest.raises(bd.BuildError, match=f"record_format was None, now {records.RECORD_FORMAT}"):
        _build(sample, out, resume=True)
