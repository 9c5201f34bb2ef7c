"""Time of the consistent-state decoder per state, with random probabilities.

    python -m benchmarks.consistent [--states 300] [--seed 0] [--gridworld-domain FILE]

Per domain: the 20BN domain (151 propositions, no evidence), and Gridworld with its
static layout fixed from `:init` as evidence (where the enumeration of its consistent
states gives a second decoder to compare against). Probabilities are uniform in [0, 1]
per proposition, the hardest case for the solver (a trained model is mostly confident,
and a state whose thresholded form already obeys the axioms costs no solver call). Prints
the median, 90th percentile and largest wall time per state, the median CPU time of this
process per state (what the wall time would be on an idle machine: shared cores inflate the
wall time, not the CPU time), the share of thresholded and
decoded states that break an axiom, and, for Gridworld, the enumeration's time per state
beside the solver's and how many decoded states lie outside the enumeration (0 once the
axioms state every invariant). `--gridworld-domain` decodes under another Gridworld domain
file (e.g. an older one, `git show REV:gp_jax/envs/gridworld/domain.pddl > old.pddl`); the
enumeration is the same. Target: median at most 20 ms per state on the 20BN domain.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gp_jax.envs import gridworld
from gp_jax.envs.gridworld import load_pddl as gridworld_pddl
from gp_jax.envs.gridworld.sampler import consistent_states, layout_evidence
from gp_jax.envs.twentybn import load_pddl as twentybn_pddl
from gp_jax.pddl import Pddl
from gp_jax.pddl.consistent import breaks_axioms, most_likely_state

TARGET_MS = 20.0


def _time(
    pddl: Pddl, probs: np.ndarray, evidence: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decoded states bool [B, N], the wall seconds and the CPU seconds each took [B]."""
    states, wall, cpu = [], [], []
    for p in probs:
        t, c = time.perf_counter(), time.process_time()
        states.append(most_likely_state(pddl, p, evidence=evidence))
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return np.stack(states), np.asarray(wall), np.asarray(cpu)


def _enumeration_seconds(states: np.ndarray, probs: np.ndarray) -> float:
    """Seconds per state of the argmax over enumerated states [S, N]."""
    t = time.perf_counter()
    q = np.clip(probs, 1e-6, 1 - 1e-6)
    scores = np.log(q) @ states.T.astype(float) + np.log1p(-q) @ (~states).T.astype(float)
    scores.argmax(axis=1)
    return (time.perf_counter() - t) / len(probs)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.consistent", description=__doc__)
    ap.add_argument("--states", type=int, default=300, help="random probability vectors")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gridworld-domain", help="decode Gridworld under this domain file")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)

    grid = gridworld_pddl()
    if args.gridworld_domain:
        grid = Pddl.load(
            args.gridworld_domain,
            gridworld.PROBLEM_PATH,
            frame=gridworld.FRAME,
            distinct_arguments=True,
        )
    cases = [
        ("20BN", twentybn_pddl(), None, None),
        ("Gridworld + layout", grid, layout_evidence(grid), grid),
    ]
    head = (
        f"{'domain':<20} {'N':>4} {'clauses':>7} {'median ms':>9} {'p90 ms':>7} {'max ms':>7} "
        f"{'CPU ms':>6} "
        f"{'target':>6} {'thr. broken':>11} {'dec. broken':>11} {'enum. ms':>8} {'dec./enum.':>10} "
        f"{'outside enum.':>13}"
    )
    print(head)
    for name, pddl, evidence, enumerable in cases:
        probs = rng.random((args.states, pddl.num_propositions))
        decoded, seconds, cpu = _time(pddl, probs, evidence)
        ms = seconds * 1e3
        median = float(np.median(ms))
        enum_ms = ratio = outside = "-"
        if enumerable is not None:
            states = consistent_states(enumerable)
            e = _enumeration_seconds(states, probs) * 1e3
            enum_ms, ratio = f"{e:.2f}", f"{median / e:.1f}x"
            rows = {s.tobytes() for s in states}
            outside = f"{sum(d.tobytes() not in rows for d in decoded)}/{len(decoded)}"
        target = "ok" if median <= TARGET_MS or name != "20BN" else "MISS"
        print(
            f"{name:<20} {pddl.num_propositions:>4} {len(pddl.closure.clauses):>7} "
            f"{median:>9.2f} {np.percentile(ms, 90):>7.2f} {ms.max():>7.2f} "
            f"{np.median(cpu) * 1e3:>6.2f} "
            f"{target if name == '20BN' else '-':>6} "
            f"{breaks_axioms(pddl, probs > 0.5).mean():>11.1%} "
            f"{breaks_axioms(pddl, decoded).mean():>11.1%} {enum_ms:>8} {ratio:>10} "
            f"{outside:>13}"
        )
    print(
        f"({args.states} random states per domain, seed {args.seed}; target: 20BN median <= "
        f"{TARGET_MS:.0f} ms)"
    )


if __name__ == "__main__":
    main()
