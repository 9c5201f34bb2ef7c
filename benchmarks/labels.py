"""Parse a 20BN-sized domain and label every ground call; prints the timings.

    python -m benchmarks.labels [--domain D --problem P] [--repeats 5]

Without --domain it uses the packaged 20BN domain when it exists, else a
synthetic domain of that size (about 35 predicates, 170 actions, 4 objects,
50 axioms, effects complete with respect to the axioms). Targets: parse < 0.2 s,
all labels < 1 s on one core.
"""

from __future__ import annotations

import argparse
import random
import statistics
import time
from pathlib import Path

from gp_jax.pddl import Pddl

N_OPPOSITES = 10  # pairs u(2k), u(2k+1): exactly one holds
N_STATIC = 5
N_SYMMETRIC = 4
N_RELATIONS = 6


def synthetic_domain(n_actions: int = 170, seed: int = 0) -> tuple[str, str]:
    """A random domain whose axioms have the shapes the 20BN domain uses."""
    rng = random.Random(seed)
    unary = [f"u{i}" for i in range(2 * N_OPPOSITES)]
    static = [f"is-s{i}" for i in range(N_STATIC)]
    sym = [f"t{i}" for i in range(N_SYMMETRIC)]
    rel = [f"r{i}" for i in range(N_RELATIONS)]
    preds = (
        [f"({p} ?x - sth)" for p in unary + static]
        + ["(visible ?x - object)"]
        + [f"({p} ?x - object ?y - object)" for p in sym]
        + [f"({p} ?x - sth ?y - object)" for p in rel]
    )
    axioms = []
    for k in range(N_OPPOSITES):
        a, b = unary[2 * k], unary[2 * k + 1]
        axioms.append(f"(:axiom :vars (?x - sth) :context ({a} ?x) :implies (not ({b} ?x)))")
        axioms.append(f"(:axiom :vars (?x - sth) :context (not ({a} ?x)) :implies ({b} ?x))")
    for k, s in enumerate(static):
        axioms.append(f"(:axiom :vars (?x - sth) :context ({unary[2 * k]} ?x) :implies ({s} ?x))")
    for t in sym:
        axioms.append(f"(:axiom :vars (?x ?y - object) :context ({t} ?x ?y) :implies ({t} ?y ?x))")
    for i, r in enumerate(rel):
        t = sym[i % N_SYMMETRIC]
        axioms.append(
            f"(:axiom :vars (?x - sth ?y - object) :context ({r} ?x ?y) "
            f":implies (and ({t} ?x ?y) ({t} ?y ?x)))"
        )
        axioms.append(
            f"(:axiom :vars (?x - sth ?y ?z - object) :context (and ({r} ?x ?y) (not (= ?y ?z))) "
            f":implies (not ({r} ?x ?z)))"
        )
        axioms.append(
            f"(:axiom :vars (?x ?y - sth) :context ({r} ?x ?y) :implies (not ({r} ?y ?x)))"
        )

    def set_unary(v: str, used: set[tuple[str, int]]) -> tuple[str, str]:
        k = rng.choice([k for k in range(N_OPPOSITES) if (v, k) not in used])
        used.add((v, k))
        on, off = (unary[2 * k], unary[2 * k + 1])
        if rng.random() < 0.5:
            on, off = off, on
        # Making u(2k) true needs its static property (the axiom u(2k) -> is-s(k)).
        pre = f"({static[k]} {v})" if on == unary[2 * k] and k < N_STATIC else ""
        return pre, f"(and ({on} {v}) (not ({off} {v})))"

    def set_relation(x: str, y: str) -> tuple[str, str]:
        i = rng.randrange(N_RELATIONS)
        r, t = rel[i], sym[i % N_SYMMETRIC]
        eff = (
            f"(and ({r} {x} {y}) ({t} {x} {y}) ({t} {y} {x}) (not ({r} {y} {x})) "
            f"(forall (?z - object) (when (not (= ?z {y})) (not ({r} {x} ?z)))))"
        )
        return "", eff

    def clear_symmetric(x: str, y: str) -> tuple[str, str]:
        k = rng.randrange(N_SYMMETRIC)
        t = sym[k]
        dels = " ".join(
            f"(not ({rel[i]} {a} {b}))"
            for i in range(k, N_RELATIONS, N_SYMMETRIC)
            for a, b in ((x, y), (y, x))
        )
        return "", f"(and (not ({t} {x} {y})) (not ({t} {y} {x})) {dels})"

    def literal(vs: list[str]) -> str:
        kind = rng.random()
        if kind < 0.5:
            lit = f"({rng.choice(unary)} {rng.choice(vs)})"
        elif kind < 0.7 or len(vs) < 2:
            lit = f"({rng.choice(sym)} {rng.choice(vs)} hand)"
        else:
            x, y = rng.sample(vs, 2)
            lit = f"({rng.choice(rel + sym)} {x} {y})"
        return lit if rng.random() < 0.6 else f"(not {lit})"

    actions = []
    for n in range(n_actions):
        vs = [f"?{c}" for c in "abc"[: rng.choice([1, 1, 2, 2, 2, 3])]]
        pre = [literal(vs) for _ in range(rng.randint(2, 5))]
        pre.append(f"(visible {vs[0]})")
        if len(vs) > 1:
            pre.append(f"(not (= {vs[0]} {vs[1]}))")
        if rng.random() < 0.3:
            pre.append(f"(forall (?o - sth) (not ({rng.choice(rel)} ?o {vs[0]})))")
        if rng.random() < 0.2:
            pre.append(f"(or ({rng.choice(unary)} {vs[0]}) ({rng.choice(sym)} {vs[0]} hand))")
        effs = []
        used: set[tuple[str, int]] = set()
        pair_effect = False
        for _ in range(rng.randint(1, 3)):
            family = rng.random()
            if family < 0.5 or len(vs) < 2 or pair_effect:
                p, e = set_unary(rng.choice(vs), used)
            elif family < 0.8:
                p, e = set_relation(*rng.sample(vs, 2))
                pair_effect = True
            else:
                p, e = clear_symmetric(*rng.sample(vs, 2))
                pair_effect = True
            if p:
                pre.append(p)
            if rng.random() < 0.2:
                e = f"(when ({rng.choice(unary)} {vs[0]}) {e})"
            effs.append(e)
        params = " ".join(vs) + " - sth"
        actions.append(
            f"(:action act{n} :parameters ({params})\n  :precondition (and {' '.join(pre)})\n"
            f"  :effect (and {' '.join(effs)}))"
        )
    domain = (
        "(define (domain synthetic)\n"
        "(:requirements :strips :typing :equality :negative-preconditions :disjunctive-preconditions "
        ":quantified-preconditions :conditional-effects :domain-axioms)\n"
        "(:types sth - object)\n(:constants hand - object)\n"
        f"(:predicates {' '.join(preds)})\n" + "\n".join(actions + axioms) + ")\n"
    )
    problem = "(define (problem p) (:domain synthetic) (:objects a b c - sth) (:init))"
    return domain, problem


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domain", type=Path)
    parser.add_argument("--problem", type=Path)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    volatile: tuple[str, ...] = ("visible",)
    if args.domain:
        texts, source = (args.domain.read_text(), args.problem.read_text()), str(args.domain)
    else:
        try:
            from gp_jax.envs import twentybn

            texts = (twentybn.DOMAIN_PATH.read_text(), twentybn.PROBLEM_PATH.read_text())
            source = "packaged 20BN domain"
        except (ImportError, AttributeError, OSError):
            texts, source = synthetic_domain(), "synthetic 20BN-sized domain"

    parse_s, label_s, per_call = [], [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        pddl = Pddl.from_text(*texts, volatile=volatile, distinct_arguments=True)
        t1 = time.perf_counter()
        calls = pddl.action_calls()
        errors = 0
        for call in calls:
            try:
                pddl.partial_states(call)
            except Exception:  # noqa: BLE001 - counted and reported, the benchmark goes on
                errors += 1
        t2 = time.perf_counter()
        parse_s.append(t1 - t0)
        label_s.append(t2 - t1)
        per_call.append((t2 - t1) / max(len(calls), 1))

    n_labelled = []
    for call in calls:
        try:
            labels = pddl.partial_states(call)
        except Exception:  # noqa: BLE001 - counted above
            continue
        n_labelled += [int(labels[0].sum()), int(labels[1].sum())]
    print(f"source:             {source}")
    print(
        f"size:               {len(pddl.predicates)} predicates, {len(pddl.actions)} actions, "
        f"{len(pddl.objects)} objects, {len(pddl.propositions)} propositions over distinct "
        "objects, "
        f"{len(pddl.closure.clauses)} ground axiom clauses"
    )
    print(f"ground calls:       {len(calls)} satisfiable ({errors} raised label errors)")
    print(f"parse (median):     {statistics.median(parse_s):.3f} s   (target < 0.2 s)")
    print(
        f"all labels (median): {statistics.median(label_s):.3f} s   (target < 1 s); "
        f"{1e3 * statistics.median(per_call):.2f} ms per call"
    )
    print(f"labelled literals per image: {statistics.mean(n_labelled):.1f}")


if __name__ == "__main__":
    main()
