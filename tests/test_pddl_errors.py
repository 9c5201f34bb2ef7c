"""Every kind of PDDL error names the file, line and column; nothing else escapes the parser."""

from __future__ import annotations

import random
import re

import pddl_domains
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gp_jax.pddl import Pddl, PddlError

PROBLEM = "(define (problem p) (:domain d) (:objects a b - sth))"


def domain(body: str) -> str:
    """A small typed domain; `body` starts on line 4, column 3."""
    return (
        "(define (domain d)\n"
        "  (:types sth - object)\n"
        "  (:predicates (in ?x - sth ?y - sth) (open ?x - sth))\n"
        f"  {body})\n"
    )


def error_of(domain_text: str, problem_text: str = PROBLEM) -> PddlError:
    with pytest.raises(PddlError) as info:
        Pddl.from_text(domain_text, problem_text, domain_file="d.pddl", problem_file="p.pddl")
    return info.value


@pytest.mark.parametrize(
    ("body", "anchor", "message"),
    [
        # syntax
        ("(:action go :parameters (?x - sth) :effect (open ?x)", None, "'(' is never closed"),
        ("(:action go :parameters (?x - sth) :effect (open ?x)))", "END", "unexpected ')'"),
        (
            "(:action go :parameters (?x - sth) :effects (open ?x))",
            ":effects",
            "expected one of :parameters",
        ),
        (
            "(:action go :parameters (?x - sth) :effect (or (open ?x)))",
            "(or",
            "'or' is not allowed in an effect",
        ),
        ("(:action go :parameters (?x -) :effect (open ?x))", "-)", "expected a type after '-'"),
        (
            "(:durative-action go :parameters ())",
            "(:durative-action",
            "unsupported section ':durative-action'",
        ),
        (
            "(:action go :parameters (x) :effect (open ?x))",
            "x)",
            "expected a variable '?name', found 'x'",
        ),
        # semantic
        (
            "(:action go :parameters (?x - sth) :effect (shut ?x))",
            "(shut",
            "undeclared predicate 'shut'",
        ),
        (
            "(:action go :parameters (?x - box) :effect (open ?x))",
            "?x - box",
            "undeclared type 'box'",
        ),
        ("(:action go :parameters (?x - sth) :effect (in ?x c))", "c))", "undeclared object 'c'"),
        (
            "(:action go :parameters (?x - sth) :effect (open ?x ?x))",
            "(open",
            "'open' takes 1 argument, found 2",
        ),
        ("(:action go :parameters (?x - sth) :effect (open ?y))", "?y", "free variable '?y'"),
        (
            "(:action go :parameters (?x ?x - sth) :effect (open ?x))",
            "?x - sth",
            "duplicate parameter '?x'",
        ),
        (
            "(:action go :effect (and)) (:action go :effect (and))",
            "(:action",
            "duplicate action 'go'",
        ),
        ("(:predicates (open ?x))", "(:predicates", "duplicate section ':predicates'"),
        (
            "(:axiom :vars (?x - sth) :context (or (open ?x) (in ?x ?x)) :implies (open ?x))",
            "(or",
            "an axiom's context takes literals only",
        ),
        ("(:action go :parameters (?x - sth) :effect (sth ?x))", "(sth", "'sth' is a type"),
    ],
)
def test_error_names_file_line_column_and_expectation(body, anchor, message):
    if anchor is None:  # the unclosed '(' of define
        line, column = 1, 1
    elif anchor == "END":  # the domain's own closing ')' after the body
        line, column = 4, 3 + len(body)
    else:
        line, column = (
            4,
            3 + body.rindex(anchor) if "duplicate" in message else 3 + body.index(anchor),
        )
    err = error_of(domain(body))
    assert (err.file, err.line, err.column) == ("d.pddl", line, column), str(err)
    assert message in err.message
    assert str(err).startswith(f"d.pddl:{line}:{column}: ")


@pytest.mark.parametrize(
    ("problem", "anchor", "message"),
    [
        (
            "(define (problem p) (:domain other) (:objects a - sth))",
            "other",
            "is for domain 'other'",
        ),
        (
            "(define (problem p) (:domain d) (:objects a a - sth))",
            "a - sth",
            "duplicate object 'a'",
        ),
        ("(define (problem p) (:domain d) (:objects a - box))", "a - box", "undeclared type 'box'"),
        (
            "(define (problem p) (:domain d) (:objects a - sth) (:init (open b)))",
            "b)",
            "undeclared object 'b'",
        ),
        (
            "(define (problem p) (:domain d) (:objects a - sth z) (:init (in a z)))",
            "(in",
            "do not fit the predicate's parameter types",
        ),
        (
            "(define (problem p) (:domain d) (:objects a - sth) (:goal (opn a)))",
            "(opn",
            "undeclared predicate 'opn'",
        ),
        (
            "(define (problem p) (:objects a - sth))",
            "(define",
            "expected a '(:domain NAME)' section",
        ),
    ],
)
def test_problem_errors_name_the_problem_file(problem, anchor, message):
    err = error_of(domain("(:action go :parameters (?x - sth) :effect (open ?x))"), problem)
    assert (err.file, err.line, err.column) == ("p.pddl", 1, 1 + problem.index(anchor)), str(err)
    assert message in err.message


def test_unknown_action_or_object_in_a_call_is_a_pddl_error():
    pddl = Pddl.from_text(domain("(:action go :parameters (?x - sth) :effect (open ?x))"), PROBLEM)
    with pytest.raises(
        PddlError, match=r"unknown action 'fly' in call 'fly\(a\)': expected one of go"
    ):
        pddl.partial_states("fly(a)")
    with pytest.raises(PddlError, match=r"unknown object 'z'"):
        pddl.partial_states("go(z)")
    with pytest.raises(PddlError, match="takes 1 arguments, call 'go' gives 0"):
        pddl.apply(pddl.initial_state, "go")
    with pytest.raises(PddlError, match="malformed call"):
        pddl.partial_states("go(a,,)")
    assert pddl.partial_states("(go a)").shape == (2, 2, len(pddl.propositions))


def test_unreadable_file_is_a_pddl_error_naming_it(tmp_path):
    with pytest.raises(PddlError, match="missing.pddl:0:0: cannot read"):
        Pddl.load(tmp_path / "missing.pddl", tmp_path / "p.pddl")


def test_load_reads_files_and_reports_their_names(tmp_path):
    d, p = tmp_path / "dom.pddl", tmp_path / "prob.pddl"
    d.write_text(pddl_domains.KITCHEN_DOMAIN)
    p.write_text(pddl_domains.KITCHEN_PROBLEM.replace("(:init", "(:init (open c)"))
    with pytest.raises(PddlError, match=re.escape(f"{p}:2:") + r".*undeclared object 'c'"):
        Pddl.load(d, p)
    p.write_text(pddl_domains.KITCHEN_PROBLEM)
    assert Pddl.load(d, p).objects == ("hand", "a", "b")


def test_a_byte_order_mark_is_read_and_a_byte_not_utf8_is_located(tmp_path):
    d, p = tmp_path / "dom.pddl", tmp_path / "prob.pddl"
    d.write_bytes(b"\xef\xbb\xbf" + pddl_domains.KITCHEN_DOMAIN.encode())
    p.write_text(pddl_domains.KITCHEN_PROBLEM)
    assert Pddl.load(d, p).objects == ("hand", "a", "b")
    d.write_bytes(b"(define (domain k)\n  ; caf\xe9\n)")
    with pytest.raises(PddlError, match=re.escape(f"{d}:2:8: byte 0xe9 is not UTF-8")):
        Pddl.load(d, p)


def test_deep_nesting_is_a_pddl_error_not_a_recursion_error():
    with pytest.raises(PddlError, match="nested deeper"):
        Pddl.from_text("(" * 5000 + ")" * 5000, PROBLEM)


# -- fuzzing: nothing but PddlError may escape ----------------------------------------------

VALID = [pddl_domains.ALL[k] for k in sorted(pddl_domains.ALL)] + [
    pddl_domains.WIRES,
    pddl_domains.ROADS,
]
TOKENS = [
    "(",
    ")",
    "(",
    ")",
    "?x",
    "?y",
    "-",
    "sth",
    "object",
    "either",
    "and",
    "or",
    "not",
    "imply",
    "forall",
    "exists",
    "when",
    "=",
    ":action",
    ":parameters",
    ":precondition",
    ":effect",
    ":axiom",
    ":vars",
    ":context",
    ":implies",
    ":predicates",
    ":types",
    ":constants",
    "define",
    "domain",
    "problem",
    ":domain",
    ":objects",
    ":init",
    ":goal",
    "in",
    "hand",
    "a",
    "b",
    ":derived",
    ":functions",
    "increase",
    "(total-cost)",
    ":metric",
    "minimize",
    "number",
    "5",
    ";c\n",
    "\n",
    " ",
    "\u00e9",
    "\x00",
]


def _exercise(domain_text: str, problem_text: str) -> None:
    try:
        pddl = Pddl.from_text(domain_text, problem_text)
        for call in pddl.action_calls()[:20]:
            pddl.partial_states(call)
    except PddlError:
        pass


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.sampled_from(range(len(VALID))),
    st.lists(
        st.tuples(st.integers(0, 3000), st.integers(0, 40), st.sampled_from(TOKENS)),
        min_size=1,
        max_size=4,
    ),
    st.booleans(),
)
def test_fuzz_mutated_domains_raise_only_pddl_error(which, edits, mutate_problem):
    domain_text, problem_text = VALID[which]
    text = problem_text if mutate_problem else domain_text
    for at, cut, token in edits:
        at %= len(text) + 1
        text = text[:at] + token + text[at + cut :]
    if mutate_problem:
        _exercise(domain_text, text)
    else:
        _exercise(text, problem_text)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from(TOKENS), max_size=60))
def test_fuzz_token_soup_raises_only_pddl_error(tokens):
    soup = " ".join(tokens)
    _exercise("(define (domain d) " + soup + ")", "(define (problem p) (:domain d))")
    _exercise(soup, soup)


REPEATED_OBJECT = (
    """
(define (domain rep)
  (:requirements :strips :typing :negative-preconditions :domain-axioms)
  (:types sth)
  (:predicates (above ?x ?y - sth) (red ?x - sth))
  (:action stack :parameters (?x ?y - sth)
    :precondition (not (above ?x ?y)) :effect (above ?x ?y))
  (:axiom :vars (?x ?y - sth) :context (above ?x ?y) :implies (not (above ?y ?x))))
""",
    "(define (problem p) (:domain rep) (:objects a b - sth) (:init) (:goal (and)))",
)


# -- token-level mutations: drop, duplicate, repeat a variable; errors are located -----------

_TOKEN = re.compile(r"\(|\)|[^\s()]+")


def _mutations(text: str, rng: random.Random, n: int) -> str:
    """`text` with `n` token edits: drop a token, duplicate it, or repeat a variable."""
    spans = [m.span() for m in _TOKEN.finditer(text)]
    for _ in range(n):
        if not spans:
            break
        i = rng.randrange(len(spans))
        s, e = spans[i]
        kind = rng.randrange(3)
        if kind == 0:
            text = text[:s] + text[e:]
        elif kind == 1:
            text = text[:e] + " " + text[s:e] + text[e:]
        else:
            # Repeat a variable: another ?variable of the text takes this one's place.
            names = sorted(set(re.findall(r"\?[\w-]+", text)))
            if len(names) < 2:
                continue
            old, new = rng.sample(names, 2)
            text = re.sub(re.escape(old) + r"(?![\w-])", new, text)
        spans = [m.span() for m in _TOKEN.finditer(text)]
    return text


def test_fuzz_token_edits_raise_only_located_pddl_error():
    rng = random.Random(23)
    seen = 0
    domains = [*VALID, REPEATED_OBJECT]
    for trial in range(300):
        domain_text, problem_text = domains[trial % len(domains)]
        mutate_problem = trial % 5 == 4
        n = 1 + trial % 3
        if mutate_problem:
            problem_text = _mutations(problem_text, rng, n)
        else:
            domain_text = _mutations(domain_text, rng, n)
        try:
            pddl = Pddl.from_text(
                domain_text, problem_text, domain_file="d.pddl", problem_file="p.pddl"
            )
            for call in pddl.action_calls()[:10]:
                pddl.partial_states(call)
        except PddlError as e:
            seen += 1
            assert e.file in ("d.pddl", "p.pddl") and e.line >= 1, (str(e), domain_text)
    # The mutations must actually break domains, or the test checks nothing.
    assert seen > 50


def test_axiom_over_a_repeated_object_is_a_unit_clause():
    # With ?x = ?y the first axiom grounds to `not above(a, a) or not above(a, a)`:
    # one literal twice, which the loader must read as the unit `not above(a, a)`.
    pddl = Pddl.from_text(*REPEATED_OBJECT)
    assert pddl.num_propositions == 6
    a_on_a = pddl.index("above(a, a)")
    # Brute force: no complete state with above(a, a) satisfies the axioms.
    for bits in range(1 << pddl.num_propositions):
        state = [(bits >> i) & 1 == 1 for i in range(pddl.num_propositions)]
        if state[a_on_a]:
            assert not pddl.satisfies_axioms(state)
    # And the closure knows it without being told: every label says not above(a, a).
    assert ~a_on_a in pddl.closure.close(())
    labels = pddl.partial_states("stack(a, b)")  # [pre | post, pos | neg, N]
    assert labels[0, 1, a_on_a] and labels[1, 1, a_on_a]
