"""A small worked example of a user's own domain and videos, in the manifest format.

`make_example(out)` writes, from nothing:

    out/domain.pddl, out/problem.pddl   the example domain (a hand, a cube and a bowl)
    out/manifest.jsonl                  one line per video (`gp_jax.data.manifest`)
    out/videos/<id>.webm                real VP9 videos (PyAV), procedurally drawn scenes
    out/boxes/<id>.json                 side box files (every other video; the rest inline)
    out/frames/<id>/NNNN.jpg            one video given as a folder of frames
    out/predict/frame.jpg, boxes.json   a raw frame and its boxes, for `gp_jax.infer`

Scenes: a textured table, a blue bowl, a red cube and a skin-coloured hand, drawn as
rectangles whose boxes are the annotations. Four actions are shown: `pick-up(cube)`,
`put-down(cube)`, `put-into(cube, bowl)` (the cube disappears into the bowl) and
`take-out(cube, bowl)`. Box tracks have names of their own (`cube-1`, `bowl-1`), mapped to
the domain's objects by each line's `objects`; some lines give the action's start and end
frames, some an explicit split.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from gp_jax.data import manifest
from gp_jax.data.images import encode_jpeg
from gp_jax.data.video import write_webm

DOMAIN = """\
; The worked example's domain: a hand moves a cube in and out of a bowl.
(define (domain tabletop)
  (:requirements :strips :typing :negative-preconditions)
  (:types thing)
  (:constants hand - thing)
  (:predicates
    (visible ?x - thing)              ; has a box in the frame (volatile)
    (touching ?x - thing ?y - thing)  ; boxes overlap when true
    (held ?x - thing)
    (in ?x - thing ?y - thing))
  (:action pick-up
    :parameters (?a - thing)
    :precondition (and (visible ?a) (not (held ?a)))
    :effect (and (held ?a) (touching hand ?a)))
  (:action put-down
    :parameters (?a - thing)
    :precondition (and (visible ?a) (held ?a) (touching hand ?a))
    :effect (and (not (held ?a)) (not (touching hand ?a))))
  (:action put-into
    :parameters (?a - thing ?b - thing)
    :precondition (and (visible ?a) (visible ?b) (held ?a) (touching hand ?a) (not (in ?a ?b)))
    :effect (and (in ?a ?b) (not (held ?a)) (not (touching hand ?a)) (not (visible ?a))))
  (:action take-out
    :parameters (?a - thing ?b - thing)
    :precondition (and (in ?a ?b) (visible ?b) (not (visible ?a)))
    :effect (and (not (in ?a ?b)) (held ?a) (touching hand ?a) (visible ?a))))
"""
PROBLEM = """\
(define (problem tabletop-1) (:domain tabletop)
  (:objects cube bowl - thing))
"""
VOLATILE = ("visible",)
TRACKS = {"hand": "hand", "cube": "cube-1", "bowl": "bowl-1"}
CALLS = ("pick-up(cube)", "put-down(cube)", "put-into(cube, bowl)", "take-out(cube, bowl)")
HEIGHT, WIDTH = 96, 128
FPS = 12
MIN_FRAMES = 6  # the fewest with pre and post keyframes for every action and span
COLORS = {"hand": (224, 172, 140), "cube": (200, 40, 40), "bowl": (40, 70, 200)}

Box = tuple[float, float, float, float]  # x1 y1 x2 y2
Scene = dict[str, Box]  # track -> box; a thing out of sight has none


def _at(cx: float, cy: float, w: float, h: float) -> Box:
    return (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)


def _lerp(a: tuple[float, float], b: tuple[float, float], s: float) -> tuple[float, float]:
    s = min(max(s, 0.0), 1.0)
    return (a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s)


def _scene(call: str, t: float, rng_pos: dict[str, tuple[float, float]]) -> Scene:
    """Boxes at time t in [0, 1] of a video showing `call` (the action runs from 0.3 to 0.7)."""
    bowl_c, cube_c, hand_0 = rng_pos["bowl"], rng_pos["cube"], rng_pos["hand"]
    bowl = _at(*bowl_c, 40, 22)
    lifted = (cube_c[0], cube_c[1] - 30)
    over_bowl = (bowl_c[0], bowl_c[1] - 26)
    s = (t - 0.3) / 0.4  # progress of the action
    scene: Scene = {TRACKS["bowl"]: bowl}

    def hand_on(p: tuple[float, float]) -> Box:
        # covers 70% of the cube it holds: the contact rule's evidence of touching
        return _at(p[0] + 2, p[1] - 8, 18, 22)

    # a cube held before the action is carried in, moving with the hand (more evidence)
    carried = _lerp((lifted[0] + 12, lifted[1] - 6), lifted, t / 0.3)

    if call == "pick-up(cube)":
        cube = _lerp(cube_c, lifted, s) if t > 0.3 else cube_c
        hand = (
            hand_on(cube) if t > 0.3 else _at(*_lerp(hand_0, (cube_c[0] + 30, 20), t / 0.3), 18, 22)
        )
        scene[TRACKS["cube"]] = _at(*cube, 14, 14)
        scene[TRACKS["hand"]] = hand
    elif call == "put-down(cube)":
        cube = _lerp(lifted, cube_c, s) if t > 0.3 else carried
        scene[TRACKS["cube"]] = _at(*cube, 14, 14)
        if t < 0.7:
            scene[TRACKS["hand"]] = hand_on(cube)
        else:
            scene[TRACKS["hand"]] = _at(
                *_lerp((cube_c[0] + 30, 20), hand_0, (t - 0.7) / 0.3), 18, 22
            )
    elif call == "put-into(cube, bowl)":
        cube = _lerp(lifted, over_bowl, s) if t > 0.3 else carried
        if t < 0.7:
            scene[TRACKS["cube"]] = _at(*cube, 14, 14)
            scene[TRACKS["hand"]] = hand_on(cube)
        else:
            scene[TRACKS["hand"]] = _at(
                *_lerp((bowl_c[0] + 30, 20), hand_0, (t - 0.7) / 0.3), 18, 22
            )
    elif call == "take-out(cube, bowl)":
        if t < 0.3:
            scene[TRACKS["hand"]] = _at(*_lerp(hand_0, (bowl_c[0] + 30, 20), t / 0.3), 18, 22)
        else:
            cube = _lerp(over_bowl, lifted, s)
            scene[TRACKS["cube"]] = _at(*cube, 14, 14)
            scene[TRACKS["hand"]] = hand_on(cube)
    else:
        raise ValueError(f"the example has no script for {call!r} (calls: {CALLS})")
    return scene


def _render(scene: Scene, background: np.ndarray) -> np.ndarray:
    img = background.copy()
    for obj in ("bowl", "cube", "hand"):  # the hand in front
        box = scene.get(TRACKS[obj])
        if box is None:
            continue
        x1, y1, x2, y2 = (int(round(v)) for v in box)
        img[max(y1, 0) : max(y2, 0), max(x1, 0) : max(x2, 0)] = COLORS[obj]
    return img


def _background(rng: np.random.Generator) -> np.ndarray:
    base = rng.integers(120, 200, 3).astype(np.float32)
    img = np.empty((HEIGHT, WIDTH, 3), np.float32)
    img[:] = base
    img[int(0.6 * HEIGHT) :] = base * 0.7  # the table
    img += rng.normal(0, 6, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


@dataclasses.dataclass
class ExampleVideo:
    id: str
    call: str
    frames: list[np.ndarray]
    boxes: dict[int, dict[str, list[float]]]


def render_video(vid: str, call: str, num_frames: int, rng: np.random.Generator) -> ExampleVideo:
    """Frames uint8 [96, 128, 3] and the per-frame boxes of one video of `call`."""
    pos = {
        "bowl": (float(rng.uniform(28, 60)), float(rng.uniform(66, 78))),
        "cube": (float(rng.uniform(80, 104)), float(rng.uniform(70, 80))),
        "hand": (float(rng.uniform(100, 118)), float(rng.uniform(12, 20))),
    }
    bg = _background(rng)
    frames, boxes = [], {}
    for i in range(num_frames):
        scene = _scene(call, i / max(num_frames - 1, 1), pos)
        frames.append(_render(scene, bg))
        boxes[i] = {k: [round(v, 2) for v in b] for k, b in scene.items()}
    return ExampleVideo(vid, call, frames, boxes)


def make_example(
    out: str | Path, videos: int = 40, seconds: float = 1.0, seed: int = 0
) -> dict[str, Any]:
    """Writes the example collection (see the module docstring); returns what was made."""
    out = Path(out)
    if videos < len(CALLS):
        raise ValueError(f"videos must be >= {len(CALLS)} (one per action)")
    for sub in ("videos", "boxes", "frames", "predict"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    (out / "domain.pddl").write_text(DOMAIN)
    (out / "problem.pddl").write_text(PROBLEM)
    rng = np.random.default_rng(seed)
    num_frames = max(MIN_FRAMES, int(round(seconds * FPS)))
    start, end = int(0.3 * (num_frames - 1)), int(np.ceil(0.7 * (num_frames - 1)))
    made: dict[str, Any] = {"videos": {}, "num_frames": num_frames}
    with open(out / "manifest.jsonl", "w", encoding="utf-8") as f:
        for i in range(videos):
            call = CALLS[i % len(CALLS)]
            vid = f"ex{i:03d}"
            v = render_video(vid, call, num_frames, rng)
            if i == 1:  # one video as a folder of frames
                video = f"frames/{vid}"
                (out / video).mkdir(exist_ok=True)
                for j, img in enumerate(v.frames):
                    (out / video / f"{j:04d}.jpg").write_bytes(encode_jpeg(img, 95))
            else:
                video = f"videos/{vid}.webm"
                write_webm(out / video, v.frames, fps=FPS, crf=20)
            boxes: Any = v.boxes
            if i % 2:  # every other video: boxes in a side file
                (out / "boxes" / f"{vid}.json").write_text(
                    json.dumps({str(t): b for t, b in v.boxes.items()})
                )
                boxes = f"boxes/{vid}.json"
            split = "test" if i % 4 == 3 or i % 5 == 4 else None
            span = (start, end) if i % 3 == 0 else None
            manifest.write_line(f, vid, video, call, boxes, TRACKS, split, span)
            made["videos"][vid] = {"call": call, "video": video, "split": split, "span": span}
    # a raw frame to predict on: the cube held over the table
    v = render_video("predict", "pick-up(cube)", num_frames, np.random.default_rng(seed + 1))
    last = num_frames - 1
    (out / "predict" / "frame.jpg").write_bytes(encode_jpeg(v.frames[last], 95))
    obj_of = {t: o for o, t in TRACKS.items()}
    (out / "predict" / "boxes.json").write_text(
        json.dumps({obj_of[t]: b for t, b in v.boxes[last].items()})
    )
    return made
