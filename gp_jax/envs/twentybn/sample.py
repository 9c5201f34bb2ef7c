"""A small generated data set in the exact layouts of SSv2 and Something-Else.

Scenes are drawn procedurally: a textured background and table, a hand (a skin-coloured
ellipse) and up to three objects (coloured shapes), moving the way the video's template
says: for "Putting [a] into [b]" the hand carries a into b and lets go; for "Covering [a]
with [b]" b ends over a, which is then hidden and has no box. Videos are VP9 WebM at 12
fps, 240 px high, 427 or 320 px wide; boxes are written per frame as Something-Else does.

Layout written under `out`:

    videos/<id>.webm
    labels/{something-something-v2-,}{labels,train,validation,test}.json   (one scheme)
    boxes/bounding_box_smthsmth_part1.json, part2.json
    sample_manifest.json     what was generated (templates, defects), for tests

`defects=True` adds what real data has: a truncated video, a listed video without a file,
a video without boxes, an unknown template, frames with two hands, frames missing an
object's box, and boxes past the frame edge.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from gp_jax.data.video import write_webm
from gp_jax.envs.twentybn.ssv2 import LABEL_SCHEMES, template_key

FPS = 12
HEIGHT = 240
WIDTHS = (427, 320)
NOUNS = (
    "cup", "pen", "box", "bottle", "phone", "book", "spoon", "bowl", "remote", "glass",
    "lid", "towel", "apple", "card", "shoe",
)  # fmt: skip
UNKNOWN_TEMPLATE = "Juggling [something] and [something]"

# entity -> (cx, cy, w, h) in pixels; an entity left out is not in view
Layout = dict[str, tuple[float, float, float, float]]
Script = Callable[[float, float, float], Layout]  # (t in [0, 1], W, H) -> layout


def _lerp(t: float, keys: list[tuple[float, tuple[float, float]]]) -> tuple[float, float]:
    """Piecewise-linear path through (time, (x, y)) keys."""
    if t <= keys[0][0]:
        return keys[0][1]
    for (t0, p0), (t1, p1) in zip(keys, keys[1:], strict=False):
        if t <= t1:
            u = (t - t0) / max(t1 - t0, 1e-9)
            return (p0[0] + u * (p1[0] - p0[0]), p0[1] + u * (p1[1] - p0[1]))
    return keys[-1][1]


def _sizes(h: float) -> dict[str, tuple[float, float]]:
    return {
        "hand": (0.22 * h, 0.2 * h),
        "a": (0.17 * h, 0.17 * h),
        "b": (0.38 * h, 0.3 * h),
        "c": (0.17 * h, 0.2 * h),
        "cloth": (0.34 * h, 0.28 * h),
        "hand2": (0.22 * h, 0.2 * h),
    }


def _floor(h: float, obj_h: float) -> float:
    return 0.84 * h - obj_h / 2


def _held(p: tuple[float, float], h: float) -> tuple[float, float]:
    """Hand centre when holding an object centred at p (boxes overlap)."""
    return (p[0] - 0.05 * h, p[1] - 0.14 * h)


def _place(layout: Layout, name: str, p: tuple[float, float], h: float) -> None:
    w_, h_ = _sizes(h)[name]
    layout[name] = (p[0], p[1], w_, h_)


def _carry(
    t: float, w: float, h: float, obj: str, start: tuple[float, float], end: tuple[float, float],
    t_move: tuple[float, float] = (0.2, 0.6), retreat: tuple[float, float] | None = None,
    hold_at_end: bool = False,
) -> tuple[tuple[float, float], tuple[float, float]]:  # fmt: skip
    """(object centre, hand centre): held from `start` to `end`, then the hand retreats."""
    p = _lerp(t, [(t_move[0], start), (t_move[1], end)])
    if hold_at_end or t <= t_move[1] + 0.08:
        return p, _held(p, h)
    retreat = retreat or (0.5 * w, 0.12 * h)
    return p, _lerp(t, [(t_move[1] + 0.08, _held(end, h)), (0.95, retreat)])


def _put_into(t: float, w: float, h: float) -> Layout:
    s = _sizes(h)
    b = (0.72 * w, _floor(h, s["b"][1]))
    a0, a1 = (0.25 * w, 0.45 * h), b
    pa, ph = _carry(t, w, h, "a", a0, a1, retreat=(0.3 * w, 0.12 * h))
    out: Layout = {}
    _place(out, "b", b, h)
    _place(out, "a", pa, h)
    _place(out, "hand", ph, h)
    return out


def _pretend_put_into(t: float, w: float, h: float) -> Layout:
    s = _sizes(h)
    b = (0.72 * w, _floor(h, s["b"][1]))
    a0, near = (0.25 * w, 0.45 * h), (0.62 * w, 0.4 * h)
    pa = _lerp(t, [(0.2, a0), (0.5, near), (0.85, a0)])
    out: Layout = {}
    _place(out, "b", b, h)
    _place(out, "a", pa, h)
    _place(out, "hand", _held(pa, h), h)
    return out


def _take_out(t: float, w: float, h: float) -> Layout:
    out = _put_into(1.0 - t, w, h)
    return out


def _push(direction: int) -> Script:
    def script(t: float, w: float, h: float) -> Layout:
        s = _sizes(h)
        y = _floor(h, s["a"][1])
        x0, x1 = (0.3 * w, 0.7 * w) if direction > 0 else (0.7 * w, 0.3 * w)
        pa = _lerp(t, [(0.35, (x0, y)), (0.7, (x1, y))])
        side = -direction * (s["a"][0] / 2 + s["hand"][0] / 2 - 4)
        contact = (pa[0] + side, y - 0.02 * h)
        far = (x0 + 3.2 * side, 0.5 * h)
        if t < 0.35:
            ph = _lerp(t, [(0.0, far), (0.3, (x0 + side, y - 0.02 * h))])
        elif t <= 0.72:
            ph = contact
        else:
            ph = _lerp(t, [(0.72, contact), (1.0, (x1 + 2.5 * side, 0.35 * h))])
        out: Layout = {}
        _place(out, "a", pa, h)
        _place(out, "hand", ph, h)
        return out

    return script


def _pick_up(t: float, w: float, h: float) -> Layout:
    s = _sizes(h)
    a0 = (0.5 * w, _floor(h, s["a"][1]))
    top = (0.5 * w, 0.42 * h)
    pa = _lerp(t, [(0.4, a0), (0.8, top)])
    ph = _lerp(t, [(0.0, (0.5 * w, 0.1 * h)), (0.35, _held(a0, h))]) if t < 0.4 else _held(pa, h)
    out: Layout = {}
    _place(out, "a", pa, h)
    _place(out, "hand", ph, h)
    return out


def _put_next_to(t: float, w: float, h: float) -> Layout:
    s = _sizes(h)
    b = (0.72 * w, _floor(h, s["b"][1]))
    end = (b[0] - s["b"][0] / 2 - s["a"][0] / 2 - 0.08 * h, _floor(h, s["a"][1]))
    pa, ph = _carry(t, w, h, "a", (0.2 * w, 0.4 * h), end, retreat=(0.2 * w, 0.15 * h))
    out: Layout = {}
    _place(out, "b", b, h)
    _place(out, "a", pa, h)
    _place(out, "hand", ph, h)
    return out


def _put_onto(t: float, w: float, h: float) -> Layout:
    s = _sizes(h)
    b = (0.7 * w, _floor(h, s["b"][1]))
    end = (b[0], b[1] - s["b"][1] / 2 - s["a"][1] / 2 + 2)
    pa, ph = _carry(t, w, h, "a", (0.22 * w, 0.4 * h), end, retreat=(0.3 * w, 0.1 * h))
    out: Layout = {}
    _place(out, "b", b, h)
    _place(out, "a", pa, h)
    _place(out, "hand", ph, h)
    return out


def _cover(t: float, w: float, h: float) -> Layout:
    s = _sizes(h)
    a = (0.6 * w, _floor(h, s["a"][1]))
    over = (a[0], _floor(h, s["b"][1]))
    pb, ph = _carry(t, w, h, "b", (0.2 * w, 0.35 * h), over, retreat=(0.25 * w, 0.12 * h))
    out: Layout = {}
    if t < 0.6:  # hidden under b once b is down
        _place(out, "a", a, h)
    _place(out, "b", pb, h)
    _place(out, "hand", ph, h)
    return out


def _uncover(t: float, w: float, h: float) -> Layout:
    s = _sizes(h)
    a = (0.6 * w, _floor(h, s["a"][1]))
    over = (a[0], _floor(h, s["cloth"][1]))
    pc, ph = _carry(1.0 - t, w, h, "cloth", (0.2 * w, 0.35 * h), over, hold_at_end=True)
    out: Layout = {}
    if t > 0.4:
        _place(out, "a", a, h)
    _place(out, "cloth", pc, h)
    if t > 0.15:
        _place(out, "hand", ph, h)
    else:
        _place(out, "hand", _lerp(t, [(0.0, (0.5 * w, -0.2 * h)), (0.15, ph)]), h)
    return out


def _move_apart(reverse: bool) -> Script:
    def script(t: float, w: float, h: float) -> Layout:
        s = _sizes(h)
        tt = 1.0 - t if reverse else t
        ya, yb = _floor(h, s["a"][1]), _floor(h, s["b"][1])
        gap = s["a"][0] / 2 + s["b"][0] / 2 - 2
        pa = _lerp(tt, [(0.3, (0.5 * w - gap / 2, ya)), (0.75, (0.2 * w, ya))])
        pb = _lerp(tt, [(0.3, (0.5 * w + gap / 2, yb)), (0.75, (0.8 * w, yb))])
        out: Layout = {}
        _place(out, "a", pa, h)
        _place(out, "b", pb, h)
        _place(out, "hand", _held(pa, h), h)
        hx, hy = _held(pb, h)
        _place(out, "hand2", (hx + 0.1 * h, hy), h)  # a second hand moves b
        return out

    return script


def _put_on_table(names: tuple[str, ...]) -> Script:
    """The hand brings each object in from above the frame and sets it down."""

    def script(t: float, w: float, h: float) -> Layout:
        s = _sizes(h)
        n = len(names)
        out: Layout = {}
        for i, name in enumerate(names):
            t0, t1 = i / n, (i + 0.7) / n
            x = (0.22 + 0.56 * i / max(n - 1, 1)) * w
            start, end = (x, -0.25 * h), (x, _floor(h, s[name][1]))
            if t < t0:
                continue
            p = _lerp(t, [(t0, start), (t1, end)])
            _place(out, name, p, h)
            if t <= t1:
                _place(out, "hand", _held(p, h), h)
            elif t < (i + 1) / n:
                up = _lerp(t, [(t1, _held(end, h)), ((i + 1) / n, (x, -0.3 * h))])
                _place(out, "hand", up, h)
        return out

    return script


@dataclasses.dataclass(frozen=True)
class SampleTemplate:
    template: str
    class_id: int  # the real SSv2 class id
    script: Script


TEMPLATES = (
    SampleTemplate("Putting [something] into [something]", 106, _put_into),
    SampleTemplate("Pretending to put [something] into [something]", 72, _pretend_put_into),
    SampleTemplate("Taking [something] out of [something]", 148, _take_out),
    SampleTemplate("Pushing [something] from left to right", 93, _push(+1)),
    SampleTemplate("Pushing [something] from right to left", 94, _push(-1)),
    SampleTemplate("Picking [something] up", 47, _pick_up),
    SampleTemplate("Putting [something] next to [something]", 107, _put_next_to),
    SampleTemplate("Putting [something] onto [something]", 112, _put_onto),
    SampleTemplate("Covering [something] with [something]", 6, _cover),
    SampleTemplate("Uncovering [something]", 171, _uncover),
    SampleTemplate("Moving [something] and [something] away from each other", 36, _move_apart(False)),
    SampleTemplate("Moving [something] and [something] closer to each other", 37, _move_apart(True)),
    SampleTemplate("Putting [something] and [something] on the table", 103, _put_on_table(("a", "b"))),
    SampleTemplate(
        "Putting [something], [something] and [something] on the table", 120,
        _put_on_table(("a", "b", "c")),
    ),
)  # fmt: skip
TEMPLATE_BY_NAME = {t.template: t for t in TEMPLATES}
_CATEGORY = {"a": "0000", "b": "0001", "c": "0002"}
_SLOTS = ("a", "b", "c")

# defect name -> what build_shards should report for that video (None: still written)
DEFECT_OUTCOMES = {
    "truncated_video": "corrupt_video",
    "missing_file": "missing_file",
    "no_boxes": "no_boxes",
    "unknown_template": "unknown_template",
    "two_hands": None,
    "missing_object_boxes": None,
    "boxes_past_edge": None,
}


DEFECT_TEMPLATES = {
    "unknown_template": UNKNOWN_TEMPLATE,
    "boxes_past_edge": "Pushing [something] from left to right",
    "two_hands": "Putting [something] and [something] on the table",
}


def _texture(rng: np.random.Generator, w: int, h: int, amplitude: float) -> np.ndarray:
    """A fixed, smooth random background texture float32 [h, w, 3] around 0."""
    small = rng.normal(0, 1, (h // 12 + 1, w // 12 + 1, 3)).astype(np.float32)
    im = Image.fromarray(np.uint8(np.clip(128 + 40 * small, 0, 255)))
    big = np.asarray(im.resize((w, h), Image.BICUBIC), np.float32) - 128
    fine = rng.normal(0, 0.5, (h, w, 3)).astype(np.float32) * 40
    return (big + fine) * (amplitude / 40.0)


def _draw(img: np.ndarray, name: str, box: tuple[float, float, float, float], color) -> None:
    h, w = img.shape[:2]
    cx, cy, bw, bh = box
    x0, x1 = int(np.floor(cx - bw / 2)), int(np.ceil(cx + bw / 2))
    y0, y1 = int(np.floor(cy - bh / 2)), int(np.ceil(cy + bh / 2))
    cx0, cx1, cy0, cy1 = max(x0, 0), min(x1, w), max(y0, 0), min(y1, h)
    if cx0 >= cx1 or cy0 >= cy1:
        return
    yy, xx = np.mgrid[cy0:cy1, cx0:cx1]
    if name in ("hand", "a"):  # ellipses
        mask = ((xx + 0.5 - cx) / (bw / 2)) ** 2 + ((yy + 0.5 - cy) / (bh / 2)) ** 2 <= 1.0
    else:
        mask = np.ones(xx.shape, bool)
    region = img[cy0:cy1, cx0:cx1]
    region[mask] = color
    if name == "b":  # a container: darker inside, open at the top
        ix0, ix1 = max(x0 + 5, 0), min(x1 - 5, w)
        iy0, iy1 = max(y0, 0), min(y1 - 5, h)
        if ix0 < ix1 and iy0 < iy1:
            img[iy0:iy1, ix0:ix1] = (np.asarray(color) * 0.55).astype(np.uint8)


def _in_view(box: tuple[float, float, float, float], w: int, h: int) -> bool:
    cx, cy, bw, bh = box
    return cx + bw / 2 > 0 and cx - bw / 2 < w and cy + bh / 2 > 0 and cy - bh / 2 < h


@dataclasses.dataclass
class SampleVideo:
    id: str
    split: str
    template: str
    placeholders: list[str]
    width: int
    defects: list[str]


def render_video(
    video: SampleVideo,
    num_frames: int,
    rng: np.random.Generator,
    texture: float = 14.0,
) -> tuple[list[np.ndarray], list[dict[str, Any]]]:
    """Frames uint8 [240, W, 3] and the Something-Else frame records of one video."""
    w, h = video.width, HEIGHT
    spec = TEMPLATE_BY_NAME.get(video.template, TEMPLATES[0])
    slots = len(video.placeholders)
    base = rng.integers(60, 200, 3).astype(np.float32)
    table = (base * rng.uniform(0.5, 0.8)).astype(np.float32)
    bg = np.empty((h, w, 3), np.float32)
    bg[:] = base
    bg[int(0.7 * h) :] = table
    bg += _texture(rng, w, h, texture)
    bg = np.clip(bg, 0, 255).astype(np.uint8)
    colors = {
        "hand": (224, 172, 140),
        "a": tuple(int(c) for c in rng.integers(0, 255, 3)),
        "b": tuple(int(c) for c in rng.integers(0, 255, 3)),
        "c": tuple(int(c) for c in rng.integers(0, 255, 3)),
        "cloth": (90, 90, 200),
    }
    order = ("a", "c", "b", "cloth", "hand")
    if video.template.startswith("Putting [something] into") or video.template.startswith("Taking"):
        order = ("b", "a", "c", "cloth", "hand")  # a drawn inside b
    shift = 0.0
    if "boxes_past_edge" in video.defects:  # push the scene so a leaves the frame on the right
        shift = 0.28 * w
    second_hand = (rng.uniform(0.15, 0.85) * w, rng.uniform(0.2, 0.5) * h)
    frames, records = [], []
    for i in range(num_frames):
        t = i / max(num_frames - 1, 1)
        layout = spec.script(t, float(w), float(h))
        if shift:
            layout = {k: (v[0] + shift, *v[1:]) for k, v in layout.items()}
        two_hands = "two_hands" in video.defects and i % 3 == 0
        if two_hands and "hand2" not in layout:
            hw, hh = _sizes(h)["hand"]
            layout["hand2"] = (*second_hand, 0.8 * hw, 0.8 * hh)  # a stray second hand
        img = bg.copy()
        for name in (*order, "hand2"):
            if name in layout:
                _draw(
                    img,
                    "hand" if name == "hand2" else name,
                    layout[name],
                    colors.get(name, colors["hand"]),
                )
        frames.append(img)
        labels = []
        for name in ("hand", "hand2", *_SLOTS[:slots]):
            if name not in layout or not _in_view(layout[name], w, h):
                continue
            if "missing_object_boxes" in video.defects and name == "a" and i % 4 == 1:
                continue
            cx, cy, bw, bh = layout[name]
            box = {
                "x1": round(cx - bw / 2, 2), "y1": round(cy - bh / 2, 2),
                "x2": round(cx + bw / 2, 2), "y2": round(cy + bh / 2, 2),
            }  # fmt: skip
            if name in ("hand", "hand2"):
                labels.append(
                    {"box2d": box, "category": "hand", "gt_annotation": "object hand",
                     "standard_category": "hand"}
                )  # fmt: skip
            else:
                k = _SLOTS.index(name)
                labels.append(
                    {"box2d": box, "category": video.placeholders[k],
                     "gt_annotation": f"object {k}", "standard_category": _CATEGORY[name]}
                )  # fmt: skip
        rec: dict[str, Any] = {
            "name": f"{video.id}/{i + 1:04d}.jpg",
            "labels": labels,
            "gt_placeholders": list(video.placeholders),
            "nr_instances": len(labels),
        }
        if i % 5 == 0:  # some records carry extra keys, as the real files do
            rec["split"] = video.split
        records.append(rec)
    return frames, records


def make_sample(
    out: str | os.PathLike,
    videos: int = 60,
    defects: bool = False,
    seed: int = 0,
    naming: str = "long",
    seconds: float = 3.0,
    texture: float = 14.0,
    width: int | None = None,
) -> dict[str, Any]:
    """Writes a sample data set under `out` and returns its manifest.

    Args:
      videos: number of listed videos (the missing-file defect has no file).
      naming: "long" (something-something-v2-*.json) or "short" (labels.json, ...).
      seconds: length of each video (at 12 fps).
      texture: amplitude of the background texture (realistic JPEG sizes need some).
      width: fix every video's width (None: 427 or 320 at random).
    """
    if naming not in ("long", "short"):
        raise ValueError(f"naming must be 'long' or 'short', got {naming!r}")
    least = len(DEFECT_OUTCOMES) + 3 if defects else 3
    if videos < least:
        raise ValueError(f"videos must be >= {least} (with defects={defects})")
    rng = np.random.default_rng(seed)
    out = Path(out)
    for d in ("videos", "labels", "boxes"):
        (out / d).mkdir(parents=True, exist_ok=True)
    ids = [str(x) for x in sorted(rng.choice(np.arange(1, 220848), videos, replace=False))]
    ids = [ids[i] for i in rng.permutation(videos)]
    n_test = max(1, videos // 10)
    n_val = max(1, videos // 5)
    splits = ["test"] * n_test + ["validation"] * n_val + ["train"] * (videos - n_test - n_val)
    defect_names = list(DEFECT_OUTCOMES) if defects else []
    # defects go to official-train videos first (validation videos stay clean for the test
    # split), templates rotate from a random start so that a small sample covers them all
    order = sorted(
        range(videos), key=lambda i: ({"train": 0, "validation": 1}.get(splits[i], 2), i)
    )
    defect_of = {i: defect_names[j] for j, i in enumerate(order[: len(defect_names)])}
    start = int(rng.integers(len(TEMPLATES)))
    listed: list[SampleVideo] = []
    normal = 0
    for i, (vid, split) in enumerate(zip(ids, splits, strict=True)):
        these: list[str] = []
        if i in defect_of:
            these = [defect_of[i]]
            # fixed templates, so that only the defect decides what becomes of the video
            tmpl = DEFECT_TEMPLATES.get(these[0], "Putting [something] into [something]")
        else:
            tmpl = TEMPLATES[(start + normal) % len(TEMPLATES)].template
            normal += 1
        k = tmpl.count("[")
        nouns = [str(x) for x in rng.choice(NOUNS, k, replace=False)]
        w = width or int(WIDTHS[int(rng.integers(len(WIDTHS)))])
        listed.append(SampleVideo(vid, split, tmpl, nouns, w, these))
    num_frames = max(2, int(round(seconds * FPS)))
    parts: list[dict[str, Any]] = [{}, {}]
    for j, v in enumerate(listed):
        frames, recs = render_video(
            v, num_frames, np.random.default_rng((seed, int(v.id))), texture
        )
        if "missing_file" not in v.defects:
            path = out / "videos" / f"{v.id}.webm"
            write_webm(path, frames, fps=FPS)
            if "truncated_video" in v.defects:
                data = path.read_bytes()
                path.write_bytes(data[: len(data) // 2])
        if v.split != "test" and "no_boxes" not in v.defects:
            parts[j % 2][v.id] = recs
    scheme = LABEL_SCHEMES[0 if naming == "long" else 1]
    classes = {template_key(t.template): str(t.class_id) for t in TEMPLATES}
    _write_json(out / "labels" / scheme["labels"], classes, indent=1)
    for split in ("train", "validation", "test"):
        entries = []
        for v in listed:
            if v.split != split:
                continue
            if split == "test":
                entries.append({"id": v.id})
                continue
            label = _fill(v.template, v.placeholders)
            entries.append(
                {"id": v.id, "label": label, "template": v.template, "placeholders": v.placeholders}
            )
        _write_json(out / "labels" / scheme[split], entries)
    for i, part in enumerate(parts):
        _write_json(out / "boxes" / f"bounding_box_smthsmth_part{i + 1}.json", part)
    manifest = {
        "seed": seed,
        "naming": naming,
        "num_frames": num_frames,
        "videos": {v.id: dataclasses.asdict(v) for v in listed},
        "expected_skips": {
            v.id: DEFECT_OUTCOMES[d] for v in listed for d in v.defects if DEFECT_OUTCOMES[d]
        },
    }
    _write_json(out / "sample_manifest.json", manifest, indent=1)
    return manifest


def _fill(template: str, nouns: list[str]) -> str:
    out = template
    for n in nouns:
        start = out.index("[")
        out = out[:start] + n + out[out.index("]", start) + 1 :]
    return out[0].lower() + out[1:]


def _write_json(path: Path, data: Any, indent: int | None = None) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, indent=indent)
    os.replace(tmp, path)
