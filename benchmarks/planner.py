"""The planner against pyperplan's breadth-first search, side by side in one run.

    python -m benchmarks.planner [DOMAIN PROBLEM ...] [--generated] [--time-limit 20]

Takes (domain, problem) file pairs from the command line (e.g. the IPC
benchmark collection's depot, satellite, zenotravel, grid, freecell, barman)
and, with --generated, also plans on IPC-style problems it writes itself
(ferry, hanoi). Per problem it prints our proposition count, the number of
typed calls a full grounding would enumerate, the ground actions reachable
under the delete relaxation, the grounding time, and the BFS plan length,
expansions and search time; then pyperplan's operators, grounding time, BFS
plan length and search time (the optional extra `pip install -e ".[planner-bench]"`;
without it that column says so; it reads no numbers, so it gets `:action-costs`
domains with the costs taken out, which leaves its BFS unchanged). Every plan we find is checked step by step
with `Pddl.is_applicable` / `apply` and against the goal. With `:action-costs`
it also runs uniform-cost search and prints the plan's cost.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import random
import tempfile
import time
import warnings
from pathlib import Path

from gp_jax.pddl import Pddl
from gp_jax.pddl.planner import Planner

FERRY_DOMAIN = """(define (domain ferry) (:requirements :strips)
  (:predicates (not-eq ?x ?y) (car ?c) (location ?l) (at-ferry ?l) (at ?c ?l)
               (empty-ferry) (on ?c))
  (:action sail :parameters (?from ?to)
    :precondition (and (not-eq ?from ?to) (location ?from) (location ?to) (at-ferry ?from))
    :effect (and (at-ferry ?to) (not (at-ferry ?from))))
  (:action board :parameters (?car ?loc)
    :precondition (and (car ?car) (location ?loc) (at ?car ?loc) (at-ferry ?loc) (empty-ferry))
    :effect (and (on ?car) (not (at ?car ?loc)) (not (empty-ferry))))
  (:action debark :parameters (?car ?loc)
    :precondition (and (car ?car) (location ?loc) (on ?car) (at-ferry ?loc))
    :effect (and (at ?car ?loc) (empty-ferry) (not (on ?car)))))"""

HANOI_DOMAIN = """(define (domain hanoi) (:requirements :strips)
  (:predicates (clear ?x) (on ?x ?y) (smaller ?x ?y))
  (:action move :parameters (?disc ?from ?to)
    :precondition (and (smaller ?to ?disc) (on ?disc ?from) (clear ?disc) (clear ?to))
    :effect (and (clear ?from) (on ?disc ?to) (not (on ?disc ?from)) (not (clear ?to)))))"""


def ferry_problem(locations: int, cars: int, seed: int) -> str:
    rng = random.Random(seed)
    locs = [f"l{i}" for i in range(locations)]
    names = [f"c{i}" for i in range(cars)]
    init = [f"(location {x})" for x in locs] + [f"(car {c})" for c in names]
    init += [f"(not-eq {x} {y})" for x in locs for y in locs if x != y]
    init += ["(empty-ferry)", f"(at-ferry {rng.choice(locs)})"]
    init += [f"(at {c} {rng.choice(locs)})" for c in names]
    goal = [f"(at {c} {rng.choice(locs)})" for c in names]
    return (
        f"(define (problem ferry-l{locations}-c{cars}) (:domain ferry) "
        f"(:objects {' '.join(locs + names)}) (:init {' '.join(init)}) "
        f"(:goal (and {' '.join(goal)})))"
    )


def hanoi_problem(discs: int) -> str:
    pegs = ["peg1", "peg2", "peg3"]
    ds = [f"d{i}" for i in range(1, discs + 1)]  # d1 smallest
    init = [f"(smaller {p} {d})" for p in pegs for d in ds]
    init += [f"(smaller {ds[j]} {ds[i]})" for i in range(discs) for j in range(i + 1, discs)]
    stack = ["peg1", *reversed(ds)]  # largest at the bottom
    init += [f"(on {stack[i + 1]} {stack[i]})" for i in range(discs)]
    init += ["(clear d1)", "(clear peg2)", "(clear peg3)"]
    goal = ["peg3", *reversed(ds)]
    goal_atoms = [f"(on {goal[i + 1]} {goal[i]})" for i in range(discs)]
    return (
        f"(define (problem hanoi-{discs}) (:domain hanoi) (:objects {' '.join(pegs + ds)}) "
        f"(:init {' '.join(init)}) (:goal (and {' '.join(goal_atoms)})))"
    )


def generated(folder: Path) -> list[tuple[str, Path, Path]]:
    """IPC-style problems written to `folder`: (label, domain, problem)."""
    out = []
    for name, domain, problems in (
        (
            "ferry",
            FERRY_DOMAIN,
            [(f"l{n}-c{n - 1}", ferry_problem(n, n - 1, n)) for n in (3, 4, 5)],
        ),
        ("hanoi", HANOI_DOMAIN, [("4", hanoi_problem(4)), ("5", hanoi_problem(5))]),
    ):
        d = folder / f"{name}-domain.pddl"
        d.write_text(domain)
        for label, text in problems:
            p = folder / f"{name}-{label}.pddl"
            p.write_text(text)
            out.append((f"{name} {label}", d, p))
    return out


def typed_calls(pddl: Pddl) -> int:
    """How many calls a full grounding enumerates (every typed tuple)."""
    return sum(
        math.prod(len(pddl.objects_of(types)) for _, types in a.parameters)
        for a in pddl.actions.values()
    )


def ours(domain: Path, problem: Path, time_limit: float) -> dict:
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pddl = Pddl.load(domain, problem)
    t1 = time.perf_counter()
    planner = Planner(pddl)
    t2 = time.perf_counter()
    result = planner.search(
        pddl.initial_state, strategy="bfs", time_limit=time_limit, max_nodes=10**9
    )
    row = {
        "N": pddl.num_propositions,
        "typed": typed_calls(pddl),
        "actions": len(planner.calls),
        "parse_s": t1 - t0,
        "ground_s": t2 - t1,
        "plan": None if result.plan is None else len(result.plan),
        "expanded": result.expanded,
        "search_s": result.seconds,
        "reason": result.reason,
        "cost": None,
    }
    if result.plan is not None:
        state = pddl.initial_state
        for call in result.plan:
            assert pddl.is_applicable(state, call), f"invalid plan: {call} is not applicable"
            state = pddl.apply(state, call)
        assert pddl.holds(state, pddl.goal), "invalid plan: the goal does not hold at its end"
    if pddl.metric is not None:
        ucs = planner.search(pddl.initial_state, strategy="ucs", time_limit=time_limit)
        row["cost"] = ucs.cost
    return row


def _pyperplan_job(domain: str, problem: str, queue: mp.Queue) -> None:
    import logging

    logging.disable(logging.CRITICAL)
    from pyperplan.grounding import ground
    from pyperplan.pddl.parser import Parser
    from pyperplan.search import breadth_first_search

    t0 = time.perf_counter()
    parser = Parser(domain, problem)
    task = ground(parser.parse_problem(parser.parse_domain()))
    t1 = time.perf_counter()
    queue.put(("ground", len(task.operators), t1 - t0))
    plan = breadth_first_search(task)
    queue.put(("plan", None if plan is None else len(plan), time.perf_counter() - t1))


_COST_PARTS = ("(:functions", "(increase", "(:metric", "(= (")


def strip_costs(text: str) -> str:
    """The text without `:action-costs` (pyperplan reads no numbers; BFS ignores costs)."""
    out, i = [], 0
    lower = text.lower()
    while i < len(text):
        start = min((j for j in (lower.find(p, i) for p in _COST_PARTS) if j >= 0), default=-1)
        if start < 0:
            out.append(text[i:])
            break
        out.append(text[i:start])
        depth, j = 0, start
        while j < len(text):  # skip the balanced expression (no parentheses in comments here)
            depth += {"(": 1, ")": -1}.get(text[j], 0)
            j += 1
            if depth == 0:
                break
        i = j
    return "".join(out).replace(":action-costs", "")


def pyperplan(domain: Path, problem: Path, time_limit: float, tmp: Path) -> dict | str:
    """pyperplan's grounding and BFS in a child process (killed after the time limit)."""
    try:
        import pyperplan  # noqa: F401
    except ImportError:
        return "pyperplan is not installed (pip install pyperplan): column skipped"
    texts = [Path(f).read_text() for f in (domain, problem)]
    if ":action-costs" in texts[0]:
        domain, problem = tmp / "nocost-domain.pddl", tmp / "nocost-problem.pddl"
        domain.write_text(strip_costs(texts[0]))
        problem.write_text(strip_costs(texts[1]))
    queue: mp.Queue = mp.Queue()
    proc = mp.get_context("fork").Process(
        target=_pyperplan_job, args=(str(domain), str(problem), queue)
    )
    proc.start()
    row: dict = {"operators": None, "ground_s": None, "plan": None, "search_s": None}
    deadline = time.perf_counter() + time_limit
    received = 0
    while received < 2:
        try:
            kind, count, seconds = queue.get(timeout=0.2)
        except Exception:  # queue.Empty: still working, out of time, or failed
            if not proc.is_alive() and queue.empty():
                row["failed"] = f"error (exit {proc.exitcode})"
                break
            if time.perf_counter() > deadline:
                row["failed"] = f"> {time_limit:g} s"
                break
            continue
        received += 1
        if kind == "ground":
            row["operators"], row["ground_s"] = count, seconds
        else:
            row["plan"], row["search_s"] = count, seconds
    if proc.is_alive():
        proc.kill()
    proc.join()
    return row


def _fmt(x: object, digits: int = 2) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("files", nargs="*", help="DOMAIN PROBLEM pairs")
    parser.add_argument("--generated", action="store_true", help="add generated ferry / hanoi")
    parser.add_argument("--time-limit", type=float, default=20.0, help="seconds per search")
    args = parser.parse_args(argv)
    if len(args.files) % 2:
        parser.error("give DOMAIN PROBLEM pairs")
    jobs = [
        (f"{Path(p).parent.name} {Path(p).stem}", Path(d), Path(p))
        for d, p in zip(args.files[::2], args.files[1::2], strict=True)
    ]
    with tempfile.TemporaryDirectory() as tmp:
        if args.generated:
            jobs += generated(Path(tmp))
        if not jobs:
            parser.error("nothing to run: give DOMAIN PROBLEM pairs or --generated")
        header = (
            "| problem | N (standard PDDL) | typed calls | reachable actions | ground s | BFS plan | expanded "
            "| search s | UCS cost | pyperplan operators | pyperplan ground s | pyperplan BFS plan "
            "| pyperplan search s |"
        )
        print(header)
        print("|" + "---|" * (header.count("|") - 1))
        skipped = None
        for label, domain, problem in jobs:
            try:
                mine = ours(domain, problem, args.time_limit)
            except Exception as e:  # a parse error or an unsupported feature: say which
                print(f"| {label} | {type(e).__name__}: {str(e)[:120]} |")
                continue
            theirs = pyperplan(domain, problem, args.time_limit, Path(tmp))
            if isinstance(theirs, str):
                skipped = theirs
                theirs = {}
            plan = _fmt(mine["plan"]) if mine["plan"] is not None else mine["reason"]
            their_plan = theirs.get("failed") or _fmt(theirs.get("plan"))
            print(
                f"| {label} | {mine['N']} | {mine['typed']} | {mine['actions']} "
                f"| {_fmt(mine['ground_s'])} | {plan} | {mine['expanded']} "
                f"| {_fmt(mine['search_s'])} | {_fmt(mine['cost'])} "
                f"| {_fmt(theirs.get('operators'))} | {_fmt(theirs.get('ground_s'))} "
                f"| {their_plan} | {_fmt(theirs.get('search_s'))} |",
                flush=True,
            )
        if skipped:
            print(f"\n{skipped}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
