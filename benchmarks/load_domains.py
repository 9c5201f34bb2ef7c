"""Load every PDDL domain under some folders, in both modes: each loads or gives a located PddlError.

    python -m benchmarks.load_domains FOLDER ... [DOMAIN:PROBLEM ...] [--cpu-limit 5] [--jobs 2]
        [--per-folder N] [--labels N]

Walks the folders (e.g. a checkout of an IPC benchmark collection) for files
named `domain*.pddl` and pairs each with one problem: `instances/instance-N.pddl`
beside a `domains/domain-N.pddl`, else `problem.pddl` in the same folder, else
the smallest `*.pddl` of the `instances/` folder beside it (beside its
folder, for `domains/` and `additional-notes/`), else the smallest other
`.pddl` file of the folder. An argument `DOMAIN:PROBLEM` names a pair directly
(e.g. the original authors' 20BN domain with this project's 20BN problem). `--per-folder N`
keeps the first N domain files of each folder (natural order: a collection's per-instance
`domains/domain-1.pddl ...` start with the smallest instances).

Every pair is loaded twice, in standard mode and with `distinct_arguments=True`.
Per mode it prints how many pairs loaded, how many gave a `PddlError` that names
a file and a line, how many were refused by a grounding limit (`LimitError`, listed:
the default `PddlLimits` should refuse no real domain), how many gave an unlocated
`PddlError`, how many raised anything else (a loader defect: each is listed with its
traceback's last line), and how many ran past the CPU-time limit per load (large
groundings: neither loaded nor refused, listed; a limit in CPU seconds, so that the counts
do not depend on the machine's load). `--jobs` loads run side by side, each in its own
process. `--labels N` also computes the labels of the first N typed calls of each action
(which grounds every call's effect for the static propositions), so that the limits on
ground actions, DNF terms and label cases are met too.
"""

from __future__ import annotations

import argparse
import itertools
import multiprocessing as mp
import re
import resource
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from gp_jax.pddl import LimitError, Pddl, PddlError

MODES = {"standard": False, "distinct": True}


def _natural(path: Path) -> tuple:
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name))


def problem_for(domain: Path) -> Path | None:
    """The problem file paired with a domain file (see the module docstring)."""
    m = re.fullmatch(r"domain[-_]?(.*)\.pddl", domain.name)
    suffix = m.group(1) if m else ""
    if suffix and domain.parent.name == "domains":
        twin = domain.parent.parent / "instances" / f"instance-{suffix}.pddl"
        if twin.exists():
            return twin
    if (domain.parent / "problem.pddl").exists():
        return domain.parent / "problem.pddl"
    instances = domain.parent / "instances"
    if domain.parent.name in ("domains", "additional-notes"):
        instances = domain.parent.parent / "instances"
    if instances.is_dir():
        files = sorted(instances.glob("*.pddl"), key=lambda p: (p.stat().st_size, _natural(p)))
        if files:
            return files[0]
    others = [p for p in domain.parent.glob("*.pddl") if not p.name.startswith("domain")]
    return min(others, key=lambda p: p.stat().st_size) if others else None


def pairs(args: list[str], per_folder: int = 0) -> list[tuple[Path, Path | None]]:
    """(domain, problem) pairs of the arguments; `per_folder` > 0 keeps that many a folder."""
    out = []
    for arg in args:
        if ":" in arg and not Path(arg).exists():
            d, p = arg.split(":", 1)
            out.append((Path(d), Path(p)))
            continue
        taken: dict[Path, int] = {}
        for domain in sorted(
            Path(arg).rglob("domain*.pddl"), key=lambda p: (p.parent, _natural(p))
        ):
            taken[domain.parent] = taken.get(domain.parent, 0) + 1
            if per_folder <= 0 or taken[domain.parent] <= per_folder:
                out.append((domain, problem_for(domain)))
    return out


def _label(pddl: Pddl, per_action: int) -> None:
    """Labels of the first `per_action` typed calls of each action (a call whose labels are
    undefined, e.g. an unsatisfiable precondition, is skipped)."""
    for action in pddl.actions.values():
        domains = [pddl.objects_of(types) for _, types in action.parameters]
        for args in itertools.islice(itertools.product(*domains), per_action):
            try:
                pddl.labels(f"{action.name}({', '.join(args)})" if args else action.name)
            except LimitError:
                raise
            except PddlError:
                continue


def _load(
    domain: str, problem: str, distinct: bool, limit: float, labels: int, queue: mp.Queue
) -> None:
    cpu = max(1, round(limit))
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 1))  # SIGXCPU past the limit
    try:
        pddl = Pddl.load(domain, problem, distinct_arguments=distinct)
        _label(pddl, labels)
        queue.put(("loaded", ""))
    except LimitError as e:
        queue.put(("limit", str(e)))
    except PddlError as e:
        located = e.file in (domain, problem) and e.line >= 1
        queue.put(("located" if located else "unlocated", str(e)))
    except BaseException as e:  # noqa: BLE001 - a loader defect is what we count
        queue.put(("other", f"{type(e).__name__}: {e} | {traceback.format_exc().splitlines()[-3]}"))


def run_one(
    domain: Path, problem: Path, distinct: bool, limit: float, labels: int = 0
) -> tuple[str, str]:
    """Load in a child process so that a grounding past `limit` CPU seconds is stopped."""
    queue: mp.Queue = mp.Queue()
    proc = mp.Process(
        target=_load, args=(str(domain), str(problem), distinct, limit, labels, queue)
    )
    proc.start()
    proc.join(60 * limit)  # wall clock: a generous backstop
    if proc.is_alive():
        proc.kill()
        proc.join()
    try:
        return queue.get(timeout=1)
    except Exception:  # noqa: BLE001 - no answer: stopped by the limit (or died)
        if proc.exitcode in (-24, -9):  # SIGXCPU, or the backstop's SIGKILL
            return "timeout", f"over {limit:g} CPU s"
        return "other", f"exit code {proc.exitcode}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+", help="folders to walk, or DOMAIN:PROBLEM pairs")
    ap.add_argument("--cpu-limit", type=float, default=5.0, help="CPU seconds per load")
    ap.add_argument("--jobs", type=int, default=2, help="loads side by side")
    ap.add_argument("--per-folder", type=int, default=0, help="domain files a folder (0: all)")
    ap.add_argument("--labels", type=int, default=0, help="labelled calls an action (0: none)")
    ap.add_argument("--show", default="limit,other,unlocated,timeout", help="outcomes to list")
    args = ap.parse_args()
    found = pairs(args.paths, args.per_folder)
    show = set(args.show.split(","))
    print(f"{len(found)} domain files")
    for mode, distinct in MODES.items():
        counts = dict.fromkeys(
            ("loaded", "located", "limit", "unlocated", "other", "timeout", "no problem"), 0
        )
        start = time.perf_counter()
        todo = [(d, p) for d, p in found if p is not None]
        counts["no problem"] = len(found) - len(todo)

        def one(pair: tuple[Path, Path], distinct: bool = distinct) -> tuple[str, str]:
            return run_one(pair[0], pair[1], distinct, args.cpu_limit, args.labels)

        with ThreadPoolExecutor(args.jobs) as pool:
            results = pool.map(one, todo)
            for k, ((domain, problem), (outcome, detail)) in enumerate(
                zip(todo, results, strict=True)
            ):
                counts[outcome] += 1
                if (k + 1) % 50 == 0:
                    print(f"  [{mode}] {k + 1}/{len(todo)}: {counts}", flush=True)
                if outcome in show:
                    print(
                        f"  [{mode}] {outcome}: {domain} + {problem.name}: {detail[:300]}",
                        flush=True,
                    )
        took = time.perf_counter() - start
        print(
            f"{mode:>9}: " + ", ".join(f"{k} {v}" for k, v in counts.items()) + f" ({took:.0f} s)"
        )


if __name__ == "__main__":
    main()
