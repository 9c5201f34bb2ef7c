"""The closed-loop report: a Markdown table of the runs and a strip of an episode's frames.

The strip (after the paper's Fig. 1, top rows) shows, for each step of one episode,
the rendered true state, the action tried (and whether it failed or the world was
disturbed), and the propositions that matter for that action: the literals of its
precondition and of the goal, each with its predicted probability, green when the
prediction satisfies the literal and red when not; a trailing "!" marks a prediction
that disagrees with the true state.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gp_jax.closed_loop.executor import Episode, StepRecord, summarize
from gp_jax.closed_loop.perceive import Renderer, true_propositions
from gp_jax.pddl import Pddl
from gp_jax.pddl.logic import prop_of
from gp_jax.pddl.planner import Planner

OUTCOMES = (
    ("success_rate", "success", "{:.0%}"),
    ("mean_steps", "steps", "{:.2f}"),
    ("mean_steps_success", "steps (successes)", "{:.2f}"),
    ("mean_replans", "re-plans", "{:.2f}"),
    ("mean_failed", "failed actions", "{:.2f}"),
    ("mean_faults", "injected faults", "{:.2f}"),
    ("mean_inapplicable", "inapplicable", "{:.2f}"),
    ("mean_disturbances", "disturbances", "{:.2f}"),
)
PERCEPTION = (
    ("perception_errors_per_step", "wrong props / perceive", "{:.2f}"),
    ("steps_with_perception_error", "perceives with an error", "{:.0%}"),
    ("uncertain_actions", "actions with uncertain pre", "{:.0%}"),
    ("inapplicable_if_uncertain", "inapplicable if uncertain", "{:.0%}"),
    ("inapplicable_if_certain", "inapplicable if certain", "{:.0%}"),
    ("seconds_per_perceive_plan", "perceive+plan ms (median)", "{:.2f}"),
)


def _cell(key: str, fmt: str, value: float) -> str:
    if value != value:  # NaN
        return "-"
    if key == "seconds_per_perceive_plan":
        value *= 1e3
    return fmt.format(value)


def results_table(results: Mapping[tuple[str, str], Sequence[Episode]], columns=OUTCOMES) -> str:
    """One row per (loop, perceiver): means over its episodes of ``columns``."""
    head = ["loop", "perceiver", "episodes", *(title for _, title, _ in columns)]
    lines = [
        "| " + " | ".join(head) + " |",
        "| " + " | ".join(["---"] * 2 + ["---:"] * (len(head) - 2)) + " |",
    ]
    for (mode, perceiver), eps in results.items():
        s = summarize(eps)
        cells = [mode, perceiver, str(len(eps))]
        cells += [_cell(k, f, s[k]) for k, _, f in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reasons_table(results: Mapping[tuple[str, str], Sequence[Episode]]) -> str:
    """How the episodes of each (loop, perceiver) ended."""
    lines = ["| loop | perceiver | how episodes ended |", "| --- | --- | --- |"]
    for (mode, perceiver), eps in results.items():
        counts = Counter(ep.reason for ep in eps)
        text = ", ".join(f"{reason}: {n}" for reason, n in counts.most_common())
        lines.append(f"| {mode} | {perceiver} | {text} |")
    return "\n".join(lines)


def frequent_errors(
    episodes: Sequence[Episode], pddl: Pddl, threshold: float = 0.5, k: int = 5
) -> list[tuple[str, int]]:
    """The k most frequent perception errors over all perceptions of the episodes, as
    ("in(trophy, room_b) predicted true", count)."""
    counts: Counter[str] = Counter()
    for ep in episodes:
        for r in ep.records:
            if r.probs is None:
                continue
            believed = np.nan_to_num(r.probs, nan=0.0) >= threshold
            for n in np.flatnonzero(believed != r.state):
                said = "true" if believed[n] else "false"
                counts[f"{pddl.propositions[n]} predicted {said}"] += 1
    return counts.most_common(k)


def errors_table(
    results: Mapping[tuple[str, str], Sequence[Episode]], pddl: Pddl, threshold: float = 0.5
) -> str:
    """The most frequent perception errors of each perceiver (closed loop), or "" if none."""
    lines = ["| perceiver | most frequent perception errors (count over perceptions) |"]
    lines.append("| --- | --- |")
    for (mode, perceiver), eps in results.items():
        if mode != "closed":
            continue
        top = frequent_errors(eps, pddl, threshold)
        if top:
            lines.append(f"| {perceiver} | " + "; ".join(f"{e}: {n}" for e, n in top) + " |")
    return "\n".join(lines) if len(lines) > 2 else ""


def format_report(
    results: Mapping[tuple[str, str], Sequence[Episode]],
    settings: Mapping[str, Any],
    notes: Sequence[str] = (),
    figure: str | None = None,
    errors: str = "",
) -> str:
    """The Markdown report: settings, the results tables, how episodes ended, the most
    frequent perception errors (``errors``, from `errors_table`), definitions."""
    out = ["# Closed-loop task planning on predicted states", ""]
    out += [f"- {k}: {v}" for k, v in settings.items()]
    out += [""] + [f"> {n}" for n in notes] + ([""] if notes else [])
    out += ["## Results", "", results_table(results), "", reasons_table(results), ""]
    out += ["## Perception and speed", "", results_table(results, PERCEPTION), ""]
    if errors:
        out += [errors, ""]
    out += [
        "## Definitions",
        "",
        "- *closed* loop perceives, plans and executes the plan's first action every step; "
        "*open* loop perceives and plans once and executes the whole plan blindly.",
        "- *steps*: actions tried (mean over all episodes; *steps (successes)* over the "
        "successful ones); the budget bounds them.",
        "- *re-plans*: steps whose plan differs from the rest of the previous step's plan "
        "(after a failure, a disturbance or a changed prediction).",
        "- *failed actions*: actions that did nothing: *injected faults* (applicable, "
        "failed with probability p) plus *inapplicable* ones (their precondition did not "
        "hold in the true state).",
        "- *wrong props / perceive*: propositions whose thresholded prediction differs "
        "from the true state, per perception (the open loop perceives once per episode).",
        "- *actions with uncertain pre*: actions planned right after a perception whose "
        "precondition had a literal predicted inside the uncertain band (0.2, 0.8); "
        "*inapplicable if uncertain / certain*: how often those and the other ones were "
        "inapplicable in the true state.",
        "- *perceive+plan ms*: median wall time of one perception plus one plan on this "
        "machine (for the open loop: its single one).",
        "",
    ]
    if figure:
        out += [f"![one episode]({figure})", ""]
    return "\n".join(out)


def _literal_names(pddl: Pddl, literals, hidden: np.ndarray | None) -> list[tuple[int, str]]:
    """(literal, text) sorted by proposition, ``hidden`` propositions (bool [N]) left out."""
    out = []
    for lit in sorted(literals, key=prop_of):
        n = prop_of(lit)
        if hidden is not None and hidden[n]:
            continue
        name = pddl.propositions[n]
        out.append((lit, name if lit >= 0 else f"not {name}"))
    return out


def goal_literals(planner: Planner, goal: str) -> list[int]:
    """The literals of the goal's first DNF term (all of it for a conjunctive goal)."""
    terms = planner.goal_terms(goal)
    if not terms:
        return []
    pos, neg = terms[0]
    n = planner.pddl.num_propositions
    return [i for i in range(n) if pos >> i & 1] + [~i for i in range(n) if neg >> i & 1]


def relevant_literals(
    planner: Planner, record: StepRecord, goal: str, hidden: np.ndarray | None = None
) -> list[tuple[int, str]]:
    """Precondition literals of the step's action, then the goal's, no repeats; ``hidden``
    (bool [N], default `Pddl.static`) propositions, e.g. the known map, left out."""
    pddl = planner.pddl
    lits: list[int] = []
    if record.action is not None:
        lits += sorted(pddl.labels(record.action).pre, key=prop_of)
    lits += [g for g in goal_literals(planner, goal) if g not in lits]
    seen: set[int] = set()
    out = []
    hidden = pddl.static if hidden is None else hidden
    for lit, text in _literal_names(pddl, lits, hidden):
        if lit not in seen:
            seen.add(lit)
            out.append((lit, text))
    return out


def choose_episode(episodes: Sequence[Episode], max_steps: int = 9) -> Episode:
    """A telling episode that fits a strip: successful, at most ``max_steps`` steps, with a
    failure or a disturbance, preferring both and then more steps; else the first one."""
    telling = [
        e for e in episodes if e.success and (e.failed or e.disturbances) and e.steps <= max_steps
    ]
    if telling:
        return max(telling, key=lambda e: (bool(e.failed) + bool(e.disturbances), e.steps))
    return episodes[0]


def episode_strip(
    episode: Episode,
    planner: Planner,
    renderer: Renderer,
    path: str | os.PathLike[str],
    threshold: float = 0.5,
    max_frames: int = 10,
    max_lines: int = 9,
    hidden: np.ndarray | None = None,
) -> str:
    """Writes a PNG strip of an episode's frames with the predicted relevant literals.

    hidden: bool [N] propositions not listed (default `Pddl.static`).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pddl = planner.pddl
    records = [r for r in episode.records if r.probs is not None or r.action is not None]
    frames: list[tuple[np.ndarray, StepRecord | None]] = [(r.state, r) for r in records]
    frames = frames[: max_frames - 1] + [(episode.final, None)]
    cols = len(frames)
    fig, axes = plt.subplots(1, cols, figsize=(2.6 * cols, 5.2), squeeze=False)
    last_probs = None
    for ax, (state, rec) in zip(axes[0], frames, strict=True):
        image, _ = renderer(true_propositions(pddl, state), ())
        ax.imshow(image)
        ax.set_xticks([])
        ax.set_yticks([])
        if rec is None:
            done = "goal reached" if episode.success else episode.reason
            ax.set_title(f"end: {done}", fontsize=8)
            continue
        title = f"t={rec.t}: {rec.action or '(stop)'}"
        if rec.action is not None and rec.fault:
            title += "\nFAILED (fault)"
        elif rec.action is not None and not rec.applicable:
            title += "\nFAILED (inapplicable)"
        if rec.disturbance:
            title += f"\nthen disturbed: {rec.disturbance}"
        ax.set_title(title, fontsize=7)
        probs = rec.probs if rec.probs is not None else last_probs
        last_probs = probs
        y = -0.04
        for lit, text in relevant_literals(planner, rec, episode.goal, hidden)[:max_lines]:
            n = prop_of(lit)
            if probs is None:
                continue
            p = probs[n]
            predicted = bool(np.nan_to_num(p, nan=0.0) >= threshold)
            satisfied = predicted == (lit >= 0)
            wrong = predicted != bool(state[n])
            label = f"{text}: {p:.2f}{' !' if wrong else ''}"
            ax.text(
                0.0, y, label, transform=ax.transAxes, fontsize=6.5, va="top",
                color="tab:green" if satisfied else "tab:red",
            )  # fmt: skip
            y -= 0.065
    fig.suptitle(
        f"{episode.mode} loop, {episode.perceiver} perceiver, goal {episode.goal}: "
        f"{'success' if episode.success else 'failure'} in {episode.steps} steps "
        "(green: predicted satisfied, red: not; ! = prediction wrong)",
        fontsize=9,
    )
    fig.subplots_adjust(left=0.01, right=0.99, top=0.82, bottom=0.42, wspace=0.08)
    path = os.fspath(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
