"""gp_jax.report: Table I from known predictions equals hand-computed precision / recall / F1;
the random baseline; the comparison table; the figures are valid PNGs."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from gp_jax import report, train
from gp_jax.envs.twentybn import paper
from gp_jax.envs.twentybn import report as tb_report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# Two predicates over three propositions: p0 = "on(a, b)", "on(b, a)"; p1 = "open(a)".
PREDICATES = ("on", "open")
PROP_PREDICATE = np.array([0, 0, 1])


def _known():
    """Two examples (pre, post) of predictions and labels, counted by hand below.

    Entry (example, image, proposition): label -> prediction (> 0.5 = true)
      on:   (0,pre,0) pos -> 0.9 TP    (0,pre,1) neg -> 0.7 FP    (0,post,0) pos -> 0.2 FN
            (1,pre,0) pos -> 0.8 TP    (1,post,1) neg -> 0.1 TN   (1,post,0) pos -> NaN (absent)
            (0,post,1) unlabelled -> 0.99 (not counted)
      open: (0,pre,2) neg -> 0.6 FP    (0,post,2) pos -> 0.55 TP  (1,pre,2) neg -> 0.3 TN
            (1,post,2) neg -> 0.5 TN (0.5 is not > 0.5)
    on:   TP 2, FP 1, FN 1, TN 1 -> P 2/3, R 2/3, F1 2/3, Pos. frac. 3/5, 5 labels (Dist 5/9)
    open: TP 1, FP 1, FN 0, TN 2 -> P 1/2, R 1,   F1 2/3, Pos. frac. 1/4, 4 labels (Dist 4/9)
    Overall: TP 3, FP 2, FN 1, TN 3 -> P 3/5, R 3/4, F1 6/9 = 2/3, Pos. frac. 4/9, accuracy 6/9
    """
    probs = np.full((2, 2, 3), 0.05)
    labels = np.zeros((2, 2, 2, 3), bool)

    def put(e, i, n, sign, p):
        probs[e, i, n] = p
        if sign is not None:
            labels[e, i, 0 if sign == "pos" else 1, n] = True

    put(0, 0, 0, "pos", 0.9)
    put(0, 0, 1, "neg", 0.7)
    put(0, 1, 0, "pos", 0.2)
    put(1, 0, 0, "pos", 0.8)
    put(1, 1, 1, "neg", 0.1)
    put(1, 1, 0, "pos", np.nan)
    put(0, 1, 1, None, 0.99)
    put(0, 0, 2, "neg", 0.6)
    put(0, 1, 2, "pos", 0.55)
    put(1, 0, 2, "neg", 0.3)
    put(1, 1, 2, "neg", 0.5)
    return probs, labels


@pytest.fixture(scope="module")
def summary():
    probs, labels = _known()
    return report.summary_from_predictions(probs, labels, PROP_PREDICATE, PREDICATES)


def test_scores_from_known_predictions_equal_the_hand_counts(summary):
    on, op, ov, av = summary["on"], summary["open"], summary["Overall"], summary["Average"]
    assert (on["precision"], on["recall"], on["f1"]) == pytest.approx((2 / 3, 2 / 3, 2 / 3))
    assert (on["dist"], on["count"], on["support"]) == (pytest.approx(3 / 5), 5, 3)
    assert (op["precision"], op["recall"], op["f1"]) == pytest.approx((1 / 2, 1.0, 2 / 3))
    assert (op["dist"], op["count"]) == (pytest.approx(1 / 4), 4)
    assert (ov["precision"], ov["recall"], ov["f1"]) == pytest.approx((3 / 5, 3 / 4, 2 / 3))
    assert (ov["dist"], ov["accuracy"]) == pytest.approx((4 / 9, 6 / 9))
    assert (av["precision"], av["recall"], av["f1"]) == pytest.approx(
        ((2 / 3 + 1 / 2) / 2, (2 / 3 + 1) / 2, 2 / 3)
    )


def _cells(table: str, label: str) -> list[str]:
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] == label:
            return cells[1:]
    raise AssertionError(f"no row {label!r} in\n{table}")


def test_table_i_rows_show_the_hand_computed_values(summary):
    table = report.format_table_i(summary, paper_f1={"on": 0.63, "Overall": 0.92}, digits=3)
    head = [c.strip() for c in table.splitlines()[0].strip("|").split("|")]
    assert head == [
        "Predicate", "Dist", "Pos. frac.", "P", "R", "F1", "Random F1", "Labels", "Paper F1",
    ]  # fmt: skip
    q = 4 / 9  # the random classifier says true as often as the labels are positive
    assert _cells(table, "on") == [
        "0.556", "0.600", "0.667", "0.667", "0.667", f"{2 * 0.6 * q / (0.6 + q):.3f}", "5",
        "0.630",
    ]  # fmt: skip
    assert _cells(table, "open") == [
        "0.444", "0.250", "0.500", "1.000", "0.667", f"{2 * 0.25 * q / (0.25 + q):.3f}", "4",
        "-",
    ]  # fmt: skip
    assert _cells(table, "**Overall**")[:7] == [
        "1.000", "0.444", "0.600", "0.750", "0.667", "0.444", "9",
    ]  # fmt: skip
    rnd_avg = (2 * 0.6 * q / (0.6 + q) + 2 * 0.25 * q / (0.25 + q)) / 2
    assert _cells(table, "**Average**")[:6] == [
        "-",  # a mean of shares is no share
        "0.425",
        "0.583",
        "0.833",
        "0.667",
        f"{rnd_avg:.3f}",
    ]
    assert _cells(table, "*Random*")[:5] == ["", "0.444", "0.444", "0.444", "0.444"]
    rows = [line.split("|")[1].strip() for line in table.splitlines()[2:]]
    assert rows == ["on", "open", "**Average**", "**Overall**", "*Random*"]


def test_dist_is_each_predicates_share_of_the_labels_and_sums_to_one():
    """The paper's Dist: the column sums to 1 over the predicates, Overall is 1."""
    rng = np.random.default_rng(3)
    names = [f"p{i}" for i in range(7)]
    prop_predicate = np.repeat(np.arange(7), 3)  # 21 propositions
    labels = np.zeros((40, 2, 2, 21), bool)
    sign = rng.integers(0, 2, (40, 2, 21))
    labelled = rng.random((40, 2, 21)) < np.linspace(0.05, 0.9, 21)  # unequal shares
    labels[:, :, 0] = labelled & (sign == 0)
    labels[:, :, 1] = labelled & (sign == 1)
    s = report.summary_from_predictions(rng.random((40, 2, 21)), labels, prop_predicate, names)
    table = report.format_table_i(s, digits=4)
    dist = [float(_cells(table, n)[0]) for n in names]
    assert sum(dist) == pytest.approx(1.0, abs=len(names) * 5e-5)
    assert _cells(table, "**Overall**")[0] == "1.0000"
    for n, d in zip(names, dist, strict=True):
        assert d == pytest.approx(labels[..., prop_predicate == names.index(n)].sum() /
                                  labels.sum(), abs=5e-5)  # fmt: skip
        assert float(_cells(table, n)[1]) == pytest.approx(s[n]["dist"], abs=5e-5)
    assert len(set(dist)) > 1  # the shares differ, so a constant 1/P would fail


def test_undefined_scores_are_shown_as_dashes():
    labels = np.zeros((1, 2, 2, 3), bool)
    labels[0, 0, 1, 0] = True  # "on": one negative label only -> recall, F1 undefined
    probs = np.full((1, 2, 3), 0.2)
    s = report.summary_from_predictions(probs, labels, PROP_PREDICATE, PREDICATES)
    table = report.format_table_i(s)
    assert _cells(table, "on")[:5] == ["1.00", "0.00", "0.00", "-", "-"]
    # no labels at all: a share of 0, nothing else defined
    assert _cells(table, "open")[:6] == ["0.00", "-", "-", "-", "-", "-"]


def test_random_baseline_is_the_expected_score_of_a_label_rate_coin(summary):
    rnd = report.random_baseline(summary)
    q = 4 / 9
    # simulate the coin: precision -> Pos. frac., recall -> q
    rng = np.random.default_rng(0)
    pos = np.r_[np.ones(3_000), np.zeros(2_000)].astype(bool)  # "on": Pos. frac. 3/5
    says = rng.random((50, pos.size)) < q
    tp = (says & pos).sum(1)
    assert rnd["on"]["precision"] == pytest.approx((tp / says.sum(1)).mean(), abs=0.01)
    assert rnd["on"]["recall"] == pytest.approx((tp / pos.sum()).mean(), abs=0.01)
    assert rnd["Overall"] == pytest.approx({"precision": q, "recall": q, "f1": q})


def test_comparison_puts_runs_side_by_side(summary):
    other = {k: dict(v, f1=v["f1"] / 2) for k, v in summary.items()}
    table = report.format_comparison(
        {"DNF CE": summary, "DNF WCE": other}, paper_f1={"DNF WCE": {"on": 0.62}}, digits=3
    )
    head = [c.strip() for c in table.splitlines()[0].strip("|").split("|")]
    assert head == [
        "Predicate", "Dist", "Pos. frac.", "DNF CE P", "DNF CE R", "DNF CE F1", "DNF WCE P", "DNF WCE R",
        "DNF WCE F1", "Random F1", "Paper DNF WCE F1",
    ]  # fmt: skip
    on = _cells(table, "on")
    assert on[:8] == ["0.556", "0.600", "0.667", "0.667", "0.667", "0.667", "0.667", "0.333"]
    assert on[-1] == "0.620"
    with pytest.raises(ValueError, match="different predicates"):
        report.format_comparison({"a": summary, "b": {"x": summary["on"], **summary}})


def test_paper_numbers_cover_the_35_predicates():
    for loss in ("ce", "wce"):
        assert len(paper.PAPER_20BN[loss]["f1"]) == 35
    assert paper.PAPER_20BN["wce"]["f1"]["twisted"] == 0.46
    assert (paper.PAPER_20BN["ce"]["Average"], paper.PAPER_20BN["wce"]["Average"]) == (0.6, 0.65)


def _assert_png(path: Path) -> None:
    from PIL import Image

    assert path.read_bytes()[:8] == PNG_MAGIC
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == "PNG" and min(im.size) > 100


def test_figures_are_valid_pngs(summary, tmp_path):
    report.plot_per_predicate_f1({"DNF CE": summary, "DNF WCE": summary}, tmp_path / "f1.png")
    records = [
        {"kind": "train_step", "epoch": 1, "step": s, "loss": 3.0 - s / 4} for s in range(1, 5)
    ]
    for split in ("train", "val"):
        for e in (1, 2):
            records.append({"kind": "epoch", "split": split, "epoch": e, "step": 2 * e,
                            "loss": 2.0 / e, "overall_f1": 0.4 * e, "average_f1": 0.3 * e})  # fmt: skip
    report.plot_curves(records, tmp_path / "curves.png", "t")
    images = np.zeros((2, 48, 64, 3), np.uint8)
    boxes = np.array([[[2, 2, 20, 20], [30, 10, 60, 40]]] * 2, np.float32)
    present = np.array([[True, True], [True, False]])
    lits = [[("on(a, b)", 0.8, True), ("not open(a)", 0.3, False)], [("on(b, a)", np.nan, None)]]
    tb_report.plot_keyframes(tmp_path / "fig.png", images, boxes, present, ("a", "b"), lits, "x")
    for name in ("f1.png", "curves.png", "fig.png"):
        _assert_png(tmp_path / name)


def test_metrics_reader_skips_a_cut_line(tmp_path):
    path = tmp_path / "metrics.jsonl"
    path.write_text('{"kind": "epoch", "step": 1}\n{"kind": "ep')
    assert train.read_metrics(tmp_path) == [{"kind": "epoch", "step": 1}]
    assert train.read_metrics(tmp_path, kind="train_step") == []
    assert train.read_metrics(tmp_path / "none") == []


def test_shape_errors_name_the_expected_shapes():
    with pytest.raises(ValueError, match=re.escape("probs [E, 2, N] and labels [E, 2, 2, N]")):
        report.summary_from_predictions(
            np.zeros((1, 2, 3)), np.zeros((1, 2, 3), bool), PROP_PREDICATE, PREDICATES
        )
