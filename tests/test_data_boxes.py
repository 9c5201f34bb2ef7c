"""gp_jax.data.boxes in the build: the manifest reader skips the boxes the rule refuses."""

from __future__ import annotations

import json

from gp_jax.data import build_stages as stages
from gp_jax.data import example, manifest


def test_a_manifest_box_no_float_holds_costs_only_its_line(tmp_path):
    example.make_example(tmp_path, videos=5, seconds=0.5, seed=3)
    path = tmp_path / "manifest.jsonl"
    good = [json.loads(x) for x in path.read_text().splitlines()]
    inline = next(e for e in good if isinstance(e["boxes"], dict))
    first = min(inline["boxes"], key=int)
    bad = {  # JSON text of the hand's box: an integer of 400 digits, one past float32, flipped
        "huge": "[1, 2, 3, 1" + "0" * 400 + "]",
        "past_f32": "[1, 2, 3, 3.5e38]",
        "flipped": "[30, 2, 10, 40]",
    }
    lines = [json.dumps(e) for e in good]
    for vid, box in bad.items():
        entry = json.dumps({**inline, "id": vid, "boxes": {first: {"hand": "BOX"}}})
        lines.append(entry.replace('"BOX"', box))
    path.write_text("\n".join(lines) + "\n")
    pddl = stages.domain_from_files(tmp_path / "domain.pddl", tmp_path / "problem.pddl").pddl
    out = manifest.listing(path, pddl)
    assert {c.id for c in out.candidates} == {e["id"] for e in good}
    # the 400-digit integer is refused as JSON text, before the line's id is read
    huge = f"{path.name}:{len(good) + 1}"
    assert out.skipped["malformed_line"] == [huge, "past_f32", "flipped"]
    where = {vid: f"{path}:{len(good) + i + 1} (id {vid!r}): boxes frame {first} track 'hand'"
             for i, vid in enumerate(bad)}  # fmt: skip
    assert (
        out.details[huge]
        == f"{path}:{len(good) + 1}: an integer of 401 digits (expected at most 100)"
    )
    assert out.details["past_f32"] == (
        f"{where['past_f32']}: box [1, 2, 3, 3.5e+38] is not finite as float32 (expected "
        "coordinates of magnitude <= 3.4028234663852886e+38, the largest float32)"
    )
    assert out.details["flipped"].startswith(where["flipped"] + ": box [30, 2, 10, 40] has x2 < x1")
