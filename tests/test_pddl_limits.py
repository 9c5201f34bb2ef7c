"""Grounding limits: a domain that would ground past one is refused at once, located, by how much.

Every hostile domain here would take gigabytes or hours to ground; each refusal is timed (well
under a second) and traced (a few MiB at most), and raising the named limit lets a domain through.
"""

from __future__ import annotations

import pickle
import random
import time
import tracemalloc

import pytest

from data_prep import build_shards
from gp_jax.pddl import LimitError, Pddl, PddlLimits, logic
from gp_jax.pddl.combos import Layout
from gp_jax.pddl.planner import Planner
from gp_jax.pddl.stored import pddl_from_metadata, pddl_metadata

OBJECTS = " ".join(f"o{i}" for i in range(30))
PROBLEM = f"(define (problem p) (:domain d) (:objects {OBJECTS}) (:init))"


def domain(predicates: str, *body: str) -> str:
    """A domain whose predicates are on line 3 and whose first body line is line 4."""
    return (
        "(define (domain d)\n"
        "  (:requirements :adl :domain-axioms :derived-predicates)\n"
        f"  (:predicates (p ?x) (q ?x) {predicates})\n" + "".join(f"  {b}\n" for b in body) + ")"
    )


GO = "(:action go :parameters (?x) :precondition (p ?x) :effect (q ?x))"
# 30 conjuncts (or (pK ?x) (qK ?x)): 2^30 DNF terms
FLAT_ORS = domain(
    " ".join(f"(p{k} ?x) (q{k} ?x)" for k in range(30)),
    "(:action a :parameters (?x) :precondition (and "
    + " ".join(f"(or (p{k} ?x) (q{k} ?x))" for k in range(30))
    + ") :effect (p ?x))",
)


@pytest.fixture(autouse=True, scope="module")
def _parser_built() -> None:
    """The first parse builds the grammar: not part of any refusal's time."""
    load(domain("", GO))


def refusal(build, limit: str, line: int, value: int | None = None) -> LimitError:
    """The LimitError of `build()`, after checking that it came fast (timed) and small (traced)."""
    start = time.perf_counter()
    with pytest.raises(LimitError):
        build()
    took = time.perf_counter() - start
    tracemalloc.start()
    try:
        with pytest.raises(LimitError) as info:
            build()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    e = info.value
    assert took < 0.5, f"refused after {took:.2f} s"
    assert peak < 20 * 2**20, f"allocated {peak / 2**20:.0f} MiB before refusing"
    assert (e.name, e.line) == (limit, line), str(e)
    assert e.file == ("d.pddl" if line else "<string>")
    assert e.count > e.limit == (value or getattr(PddlLimits(), limit))
    assert f"{e.count:,}" in e.message and f"{e.limit:,}" in e.message
    assert f"PddlLimits({limit}=N)" in e.message and f"--pddl-limit {limit}=N" in e.message
    return e


def load(domain_text: str, problem_text: str = PROBLEM, **kw) -> Pddl:
    return Pddl.from_text(domain_text, problem_text, domain_file="d.pddl", **kw)


@pytest.mark.parametrize("distinct", [False, True])
def test_a_six_ary_predicate_over_30_objects_is_refused_before_grounding(distinct):
    text = domain("(r ?a ?b ?c ?d ?e ?f)", GO)
    e = refusal(lambda: load(text, distinct_arguments=distinct), "propositions", 3)
    assert e.count == 30**6 + 2 * 30
    assert "predicate 'r' alone has 729,000,000" in e.message


def test_action_calls_of_a_six_ary_action_are_refused_before_enumerating():
    pddl = load(domain("", "(:action six :parameters (?a ?b ?c ?d ?e ?f) :effect (p ?a))"))
    e = refusal(pddl.action_calls, "ground_actions", 4)
    assert e.count == 30**6 and "action 'six' alone has 729,000,000 typed calls" in e.message
    # Labels read the static propositions, which ground every typed call's effect.
    refusal(lambda: pddl.partial_states("six(o1, o2, o3, o4, o5, o6)"), "ground_actions", 4)


def test_a_precondition_of_30_flat_disjunctions_is_refused_before_multiplying_out():
    pddl = load(FLAT_ORS, "(define (problem p) (:domain d) (:objects o1) (:init))")
    e = refusal(lambda: pddl.partial_states("a(o1)"), "dnf_terms", 4)
    assert e.column == FLAT_ORS.splitlines()[3].index("(and") + 1
    assert e.message.startswith("a(o1): ") and "up to 1,073,741,824 from all 30" in e.message
    refusal(lambda: pddl.action_calls(), "dnf_terms", 4)


@pytest.mark.parametrize(
    ("body", "limit", "line"),
    [
        # a quantifier over 30^5 bindings, and the same nested five deep
        (
            "(:action a :parameters (?x) :precondition (forall (?a ?b ?c ?d ?e) (not (p ?a)))"
            " :effect (q ?x))",
            "formula_size",
            4,
        ),
        (
            "(:action a :parameters (?x) :precondition (forall (?a) (forall (?b) (forall (?c)"
            " (forall (?d) (forall (?e) (or (p ?a) (q ?e))))))) :effect (q ?x))",
            "formula_size",
            4,
        ),
        ("(:action a :parameters () :effect (forall (?a ?b ?c ?d ?e) (p ?a)))", "formula_size", 4),
        ("(:axiom :vars (?a ?b ?c ?d ?e) :context (p ?a) :implies (q ?b))", "formula_size", 4),
        ("(:derived (r ?x) (exists (?a ?b ?c ?d ?e) (p ?a)))", "formula_size", 4),
    ],
)
def test_quantifiers_that_expand_past_the_formula_size_are_refused(body, limit, line):
    def build() -> None:
        pddl = load(domain("(r ?x)", body))
        if "action a" in body:
            pddl.partial_states("a(o1)" if "(?x)" in body else "a")

    e = refusal(build, limit, line)
    assert "ranges over" in e.message or "assignments of its variables" in e.message


def test_a_label_split_on_unknown_when_conditions_is_refused_past_the_case_limit():
    text = domain("", "(:action a :parameters () :effect (forall (?x) (when (p ?x) (q ?x))))")
    pddl = load(text, limits=PddlLimits(label_cases=4096))
    e = refusal(lambda: pddl.partial_states("a"), "label_cases", 4, 4096)
    assert "the post label of a" in e.message and "'when' conditions" in e.message


def test_the_planner_refuses_unbound_parameters_past_the_ground_action_limit():
    pddl = load(domain("", "(:action six :parameters (?a ?b ?c ?d ?e ?f) :effect (p ?a))"))
    e = refusal(lambda: Planner(pddl).search(pddl.initial_state), "ground_actions", 4)
    assert "relaxed reachability" in e.message


def test_the_network_grid_of_many_objects_and_a_wide_predicate_is_refused():
    # 720 propositions over 6 objects of type t, but the grid takes all 30 objects 6 at a time
    text = """(define (domain d) (:requirements :typing) (:types t)
      (:predicates (r ?a - t ?b - t ?c - t ?d - t ?e - t ?f - t) (p ?x)))"""
    problem = PROBLEM.replace("o0 o1 o2 o3 o4 o5", "o0 o1 o2 o3 o4 o5 - t")
    pddl = load(text, problem, distinct_arguments=True)
    assert pddl.num_propositions == 720 + 30
    e = refusal(lambda: Layout.from_pddl(pddl), "propositions", 0)
    assert "the network's grid of domain 'd'" in e.message


def test_a_count_at_the_limit_loads_and_one_past_it_is_refused():
    # 8 objects: p, q have 8 propositions each and r 8^3, 528 in all; go has 8 calls
    problem = "(define (problem p) (:domain d) (:objects a b c e f g h i) (:init))"
    text = domain("(r ?a ?b ?c)", GO)
    assert load(text, problem, limits=PddlLimits(propositions=528)).num_propositions == 528
    with pytest.raises(LimitError, match="528 propositions, 1.002x the limit of 527"):
        load(text, problem, limits=PddlLimits(propositions=527))
    pddl = load(text, problem, limits=PddlLimits(ground_actions=8))
    assert len(pddl.action_calls()) == 8
    with pytest.raises(LimitError, match="8 ground actions"):
        load(text, problem, limits=PddlLimits(ground_actions=7)).action_calls()


def test_raising_the_dnf_limit_lets_a_large_precondition_through():
    ors = domain(
        " ".join(f"(p{k} ?x) (q{k} ?x)" for k in range(13)),
        "(:action a :parameters (?x) :precondition (and "
        + " ".join(f"(or (p{k} ?x) (q{k} ?x))" for k in range(13))
        + ") :effect (p ?x))",
    )
    problem = "(define (problem p) (:domain d) (:objects o1) (:init))"
    with pytest.raises(LimitError, match="8,192 DNF terms"):
        load(ors, problem).ground("a(o1)")
    raised = load(ors, problem, limits=PddlLimits(dnf_terms=2**13))
    assert len(raised.ground("a(o1)").precondition) == 2**13


def random_dnf(rng: random.Random, props: range) -> logic.Dnf:
    terms = []
    for _ in range(rng.randint(0, 4)):
        lits = rng.sample(list(props), rng.randint(0, min(3, len(props))))
        terms.append(frozenset(n if rng.random() < 0.5 else ~n for n in lits))
    return logic.simplify(terms)


def test_dnf_and_equals_the_absorbing_product_with_or_without_shared_propositions():
    """The conjunction skips absorption for parts over new propositions: same terms, same order."""
    rng = random.Random(0)

    def reference(parts: list[logic.Dnf]) -> logic.Dnf:
        result: logic.Dnf = logic.TRUE
        for part in parts:
            result = logic.simplify(
                a | b for a in result for b in part if not any(~lit in a for lit in b)
            )
            if not result:
                return logic.FALSE
        return result

    for trial in range(400):
        shared = trial % 2 == 0
        parts = [
            random_dnf(rng, range(6) if shared else range(6 * k, 6 * k + 6))
            for k in range(rng.randint(1, 4))
        ]
        assert logic.dnf_and(parts, PddlLimits()) == reference(parts)


def test_a_limit_error_pickles_whole():
    """A refusal raised in a worker process reaches the parent with its place and counts."""
    with pytest.raises(LimitError) as info:
        load(domain("(r ?a ?b ?c ?d ?e ?f)", GO))
    back = pickle.loads(pickle.dumps(info.value))
    fields = ("message", "file", "line", "column", "name", "count", "limit")
    assert [getattr(back, f) for f in fields] == [getattr(info.value, f) for f in fields]
    assert str(back) == str(info.value)


def test_raised_limits_are_stored_with_the_domain_and_the_defaults_add_nothing():
    problem = "(define (problem p) (:domain d) (:objects a b) (:init))"
    text = domain("", GO)
    assert "limits" not in pddl_metadata(load(text, problem))["pddl"]
    raised = load(text, problem, limits=PddlLimits(dnf_terms=10_000))
    meta = pddl_metadata(raised)
    assert meta["pddl"]["limits"] == {"dnf_terms": 10_000}
    assert pddl_from_metadata(meta).limits == raised.limits
    with pytest.raises(ValueError, match="unknown PDDL limit 'terms'"):
        pddl_from_metadata({**meta, "pddl": {**meta["pddl"], "limits": {"terms": 3}}})


@pytest.mark.parametrize(
    ("items", "expected"),
    [
        (["propositions=2000000"], PddlLimits(propositions=2_000_000)),
        (
            ["dnf_terms=1e4", "formula_size=5_000_000"],
            PddlLimits(dnf_terms=10_000, formula_size=5_000_000),
        ),
        ([], PddlLimits()),
    ],
)
def test_limit_overrides_parse_name_equals_number(items, expected):
    assert PddlLimits.from_overrides(items) == expected


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("propositions", "expected NAME=N"),
        ("propositions=many", "expected NAME=N"),
        ("propositions=2.5", "expected NAME=N"),
        ("propositions=0", "must be a positive integer"),
        ("terms=5", "unknown PDDL limit 'terms': expected one of propositions, ground_actions"),
    ],
)
def test_bad_limit_overrides_say_what_is_expected(item, message):
    with pytest.raises(ValueError, match=message):
        PddlLimits.from_overrides([item])


def test_build_shards_refuses_a_too_large_domain_in_one_line_and_takes_raised_limits(
    tmp_path, capsys
):
    (tmp_path / "d.pddl").write_text(domain("(r ?a ?b ?c ?d ?e ?f)", GO))
    (tmp_path / "p.pddl").write_text(PROBLEM)
    argv = ["--manifest", str(tmp_path / "none.jsonl"), "--domain", str(tmp_path / "d.pddl")]
    argv += ["--problem", str(tmp_path / "p.pddl"), "--out", str(tmp_path / "out")]
    assert build_shards.main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {tmp_path / 'd.pddl'}:3:") and "\n" not in err
    assert "--pddl-limit propositions=N" in err
    with pytest.raises(SystemExit) as info:
        build_shards.parse_args([*argv, "--pddl-limit", "props=3"])
    assert info.value.code == 2
    assert "--pddl-limit: unknown PDDL limit 'props'" in capsys.readouterr().err
    args = build_shards.parse_args([*argv, "--pddl-limit", "propositions=800000000"])
    assert args.pddl_limits == PddlLimits(propositions=800_000_000)
