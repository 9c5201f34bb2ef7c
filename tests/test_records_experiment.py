"""The worked example from nothing: manifest -> build -> train -> report -> predict.

The BUILD.md walk-through at tiny scale: six generated videos of the example's own domain,
the tiny model on 48 px frames, one training step.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from data_prep import build_shards, make_example
from gp_jax import configs, experiment, infer
from gp_jax.data import example, records

REPO = Path(__file__).resolve().parents[1]


def _config(data_dir: Path):
    config = configs.load(REPO / "configs" / "dnf_wce.py", "quick")
    config.data_dir = str(data_dir)
    config.num_epochs = 1
    config.batch_size = 4
    config.input.height = config.input.width = 48
    config.log_every_steps = 1
    config.progress = False
    return config


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> tuple[Path, Path, Path]:
    root = tmp_path_factory.mktemp("example")
    src, data, work = root / "src", root / "records", root / "run"
    assert make_example.main(["--out", str(src), "--videos", "6", "--seconds", "0.5"]) == 0
    rc = build_shards.main(
        ["--manifest", str(src / "manifest.jsonl"), "--domain", str(src / "domain.pddl"),
         "--problem", str(src / "problem.pddl"), "--volatile", "visible", "--out", str(data),
         "--frames-per-phase", "2", "--no-progress"]
    )  # fmt: skip
    assert rc == 0
    assert experiment.run(_config(data), work) == 0
    return src, data, work


def test_the_example_builds_trains_and_reports_its_own_domain(trained):
    src, data, work = trained
    report = json.loads((data / "build_report.json").read_text())
    assert report["counts"]["written"] == 6 and report["counts"]["skipped"] == 0
    meta = records.read_metadata(data)
    assert meta["source"] == "manifest" and meta["domain"] == "tabletop"
    assert meta["label_rule"] == {"frame": "stated", "volatile": ["visible"], "derived": []}
    pddl = example_pddl(src)
    assert meta["domain_hash"] == pddl.hash
    for split in ("train", "val", "test"):
        for ex in records.open_split(data, split):  # the labels are the domain's own
            np.testing.assert_array_equal(ex["labels"], pddl.partial_states(ex["action"]))
    results = json.loads((work / "results.json").read_text())
    assert list(results["test"]["metrics"])[:4] == ["visible", "touching", "held", "in"]
    text = (work / "report.md").read_text()
    assert text.startswith("# tabletop: DNF WCE (test split)")
    for predicate in ("visible", "touching", "held", "in"):
        assert f"| {predicate} |" in text
    for name in ("per_predicate_f1.png", "curves.png"):
        assert (work / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert results["step"] == 1


def example_pddl(src: Path):
    from gp_jax.pddl import Pddl

    return Pddl.load(
        src / "domain.pddl", src / "problem.pddl", volatile=example.VOLATILE,
        distinct_arguments=True,
    )  # fmt: skip


def test_the_restored_model_predicts_the_example_propositions_from_a_raw_frame(trained, capsys):
    src, data, work = trained
    predictor = infer.Predictor.restore(work)
    assert list(predictor.layout.propositions) == records.read_metadata(data)["propositions"]
    image = infer.load_image(src / "predict" / "frame.jpg")
    boxes = infer.load_boxes(str(src / "predict" / "boxes.json"))
    assert image.shape[:2] == (example.HEIGHT, example.WIDTH) and set(boxes) == {
        "hand", "cube", "bowl",
    }  # fmt: skip
    probs = predictor.predict(image, boxes)
    assert set(probs) == set(predictor.layout.propositions)  # every object has a box
    assert all(0.0 < p < 1.0 for p in probs.values())
    # the same frame without the bowl: propositions about it are left out
    no_bowl = predictor.predict(image, {k: v for k, v in boxes.items() if k != "bowl"})
    assert set(no_bowl) == {p for p in probs if "bowl" not in p}
    rc = infer.main(["--checkpoint", str(work), "--image", str(src / "predict" / "frame.jpg"),
                     "--boxes", str(src / "predict" / "boxes.json")])  # fmt: skip
    assert rc == 0
    rows = [r.split("|") for r in capsys.readouterr().out.splitlines()[2:] if r.startswith("|")]
    printed = {r[1].strip(): float(r[2]) for r in rows}
    assert printed.keys() == probs.keys()
    for prop, p in printed.items():
        assert p == pytest.approx(probs[prop], abs=5e-5)


def test_records_without_a_train_split_stop_with_build_instructions(tmp_path, capsys):
    config = _config(tmp_path / "nothing")
    assert experiment.run(config, tmp_path / "run") == 2
    err = capsys.readouterr().err
    assert "python -m data_prep.build_shards --manifest" in err
    assert "python -m data_prep.make_example" in err


def test_the_own_domain_run_decodes_states_from_the_checkpoint_alone(trained):
    """The records carry the domain text, the checkpoint too: predict_state decodes with
    the example's own axioms; the report rows the decoded states beside the thresholded."""
    from gp_jax.pddl import consistent

    src, data, work = trained
    pddl = example_pddl(src)
    stored = records.read_metadata(data)["pddl"]
    assert stored["domain"] == (src / "domain.pddl").read_text()
    results = json.loads((work / "results.json").read_text())
    decoded = results["decoded"]
    assert decoded["decoded"]["num_breaking"] == 0
    assert decoded["threshold"]["overall_f1"] == pytest.approx(results["test"]["overall_f1"])
    text = (work / "report.md").read_text()
    assert "## Consistent states" in text and "## Calibration" in text
    predictor = infer.Predictor.restore(work)
    assert predictor.metadata["box_evidence"] is None  # a user's domain names none here
    assert predictor.calibrated == bool(results["split_sizes"].get("val"))
    image = infer.load_image(src / "predict" / "frame.jpg")
    boxes = infer.load_boxes(str(src / "predict" / "boxes.json"))
    state, _ = predictor.decode_state(image, boxes)
    assert not consistent.breaks_axioms(pddl, state[None])[0]
    named = predictor.predict_state(image, boxes)
    assert named == dict(zip(pddl.propositions, state.tolist(), strict=True))


def test_report_mode_evaluates_the_latest_checkpoint_again(trained):
    """``--mode=report`` (``config.mode``): fit restores the latest checkpoint, trains nothing,
    and its final test evaluation rewrites the report with the same figures."""
    _, data, work = trained
    before = json.loads((work / experiment.RESULTS_FILE).read_text())
    config = _config(data)
    config.mode = "report"
    assert experiment.run(configs.lock(config), work) == 0
    after = json.loads((work / experiment.RESULTS_FILE).read_text())
    assert after["test"]["metrics"] == before["test"]["metrics"]
    assert after["step"] == before["step"]
    assert after["timing"]["train_seconds"] == before["timing"]["train_seconds"]


def test_box_evidence_comes_from_the_config_and_names_the_records_predicates():
    """``config.box_evidence``: a user's domain names its own (default: nothing); 20BN's
    config gives the 20BN mapping; a predicate the records lack is refused by name."""
    from configs import records as records_config
    from configs import twentybn as twentybn_config
    from gp_jax.envs import twentybn
    from gp_jax.pddl.evidence import BoxEvidence

    pddl = twentybn.load_pddl()
    got = experiment.box_evidence_of(twentybn_config.get_config("wce"), pddl.predicates)
    assert got == twentybn.BOX_EVIDENCE
    config = records_config.get_config("wce")
    assert experiment.box_evidence_of(config, ("on", "visible")) is None
    config.box_evidence.contact = "on, nope"
    with pytest.raises(ValueError, match=r"'nope' not predicates of the records"):
        experiment.box_evidence_of(config, ("on", "visible"))
    config.box_evidence.contact = "on"
    config.box_evidence.visible = "visible"
    assert experiment.box_evidence_of(config, ("on", "visible")) == BoxEvidence(
        "visible", ("on",), 10.0
    )


def test_a_workdir_that_is_a_file_or_another_runs_is_one_error_line(trained, tmp_path, capsys):
    """Refused before anything is written into it, with one line that names the file or
    the running process."""
    from test_workdir import hold

    from gp_jax import workdir

    _, data, _ = trained
    path = tmp_path / "file"
    path.write_text("mine")
    assert experiment.run(_config(data), path) == 1
    err = capsys.readouterr().err.splitlines()
    assert err == [
        f"error: workdir {path}: is a file, not a folder (it is kept); give a folder's path"
    ]
    assert path.read_text() == "mine"
    proc, _ = hold(tmp_path / "busy")
    try:
        assert experiment.run(_config(data), tmp_path / "busy") == 1
    finally:
        proc.communicate("")
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: workdir {tmp_path / 'busy'} is in use")
    assert f"(pid {proc.pid} on host " in err[0]
    assert sorted(p.name for p in (tmp_path / "busy").iterdir()) == [workdir.LOCK_FILE]


def test_the_constraint_loss_takes_the_records_own_domain_clauses(trained, tmp_path):
    """``constraint_weight > 0`` trains on the clauses of the domain text the records carry
    (none at weight 0); records without that text are refused with the repair."""
    from gp_jax import loss
    from gp_jax.pddl import consistent

    src, data, _ = trained
    config = _config(data)
    assert experiment.Records(config, tmp_path / "a").clauses() is None
    config.constraint_weight = 0.5
    recs = experiment.Records(config, tmp_path / "b")
    pddl = example_pddl(src)
    clauses = recs.clauses()
    assert len(clauses) == len(consistent.axiom_clauses(pddl))  # the example states none
    assert clauses == loss.Clauses.from_pddl(pddl, recs.layout.propositions)
    del recs.meta["pddl"]
    with pytest.raises(ValueError, match="no domain text, which config.constraint_weight"):
        recs.clauses()
