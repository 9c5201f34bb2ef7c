"""A small domain whose axioms have every shape the grounder supports (14 propositions).

`ROOMS_DOMAIN`'s axioms: an `exists` conclusion ("a thing not held is somewhere"), "at
most one" pairs, a `forall` conclusion, a disjunction with an `exists`, a disjunction of
conjunctions, an `imply` conclusion under an empty context. `rooms_axioms_hold` states the
same invariants in plain Python, independently of the grounder. The actions' preconditions
guard every axiom, so each action maps a state that satisfies them to one that does (the
tests check this by brute force before relying on it).
"""

from __future__ import annotations

from collections.abc import Mapping

ROOMS_DOMAIN = """
(define (domain rooms)
  (:requirements :strips :typing :negative-preconditions :disjunctive-preconditions
                 :quantified-preconditions :equality :domain-axioms)
  (:types thing place)
  (:constants t1 t2 - thing p1 - place)
  (:predicates (in ?t - thing ?p - place) (held ?t - thing) (lit ?p - place) (open ?p - place))

  (:action move
    :parameters (?t - thing ?p - place ?q - place)
    :precondition (and (in ?t ?p) (not (= ?p ?q))
      (imply (lit ?p) (or (open ?p) (exists (?u - thing) (and (not (= ?u ?t)) (in ?u ?p)))))
      (imply (and (= ?t t2) (open ?p) (not (lit ?p))) (and (held t1) (not (held t2)))))
    :effect (and (not (in ?t ?p)) (in ?t ?q)))
  (:action pick
    :parameters (?t - thing ?p - place)
    :precondition (and (in ?t ?p) (forall (?u - thing) (not (held ?u))) (lit p1)
      (imply (lit ?p) (or (open ?p) (exists (?u - thing) (and (not (= ?u ?t)) (in ?u ?p)))))
      (forall (?r - place) (imply (and (open ?r) (not (lit ?r)))
                                  (and (= ?t t1) (in t2 ?r)))))
    :effect (and (held ?t) (not (in ?t ?p))))
  (:action place
    :parameters (?t - thing ?p - place)
    :precondition (and (held ?t)
      (forall (?r - place) (imply (and (open ?r) (not (lit ?r)))
                                  (or (in t2 ?r) (and (= ?t t2) (= ?r ?p))))))
    :effect (and (not (held ?t)) (in ?t ?p)))
  (:action light
    :parameters (?p - place)
    :precondition (and (not (lit ?p)) (or (open ?p) (exists (?t - thing) (in ?t ?p))))
    :effect (lit ?p))
  (:action unlight
    :parameters (?p - place)
    :precondition (and (lit ?p)
      (imply (= ?p p1) (forall (?t - thing) (not (held ?t))))
      (imply (open ?p) (or (and (held t1) (not (held t2))) (in t2 ?p))))
    :effect (not (lit ?p)))
  (:action open
    :parameters (?p - place)
    :precondition (and (not (open ?p))
      (or (lit ?p) (and (held t1) (not (held t2))) (in t2 ?p)))
    :effect (open ?p))
  (:action close
    :parameters (?p - place)
    :precondition (and (open ?p) (imply (lit ?p) (exists (?t - thing) (in ?t ?p))))
    :effect (not (open ?p)))

  ; a thing not held is somewhere
  (:axiom :vars (?t - thing) :context (not (held ?t))
    :implies (exists (?p - place) (in ?t ?p)))
  ; in at most one place
  (:axiom :vars (?t - thing ?p - place ?q - place) :context (and (in ?t ?p) (not (= ?p ?q)))
    :implies (not (in ?t ?q)))
  ; a held thing is nowhere else
  (:axiom :vars (?t - thing) :context (held ?t)
    :implies (forall (?p - place) (not (in ?t ?p))))
  ; one thing held at most
  (:axiom :vars (?a - thing ?b - thing) :context (and (held ?a) (not (= ?a ?b)))
    :implies (not (held ?b)))
  ; a lit place is open or has something in it
  (:axiom :vars (?p - place) :context (lit ?p)
    :implies (or (open ?p) (exists (?t - thing) (in ?t ?p))))
  ; an open, unlit place needs t1 held alone, or t2 in it
  (:axiom :vars (?p - place) :context (and (open ?p) (not (lit ?p)))
    :implies (or (and (held t1) (not (held t2))) (in t2 ?p)))
  ; holding anything lights p1
  (:axiom :vars (?t - thing) :context (and) :implies (imply (held ?t) (lit p1))))
"""

ROOMS_PROBLEM = """
(define (problem two) (:domain rooms) (:objects p2 p3 - place)
  (:init (in t1 p2) (in t2 p3)) (:goal (held t1)))
"""

ROOMS = (ROOMS_DOMAIN, ROOMS_PROBLEM)

THINGS = ("t1", "t2")
PLACES = ("p1", "p2", "p3")


def rooms_axioms_hold(true: Mapping[str, bool]) -> bool:
    """The axioms of `ROOMS_DOMAIN` in plain Python; `true[proposition string]`."""

    def in_(t: str, p: str) -> bool:
        return true[f"in({t}, {p})"]

    def held(t: str) -> bool:
        return true[f"held({t})"]

    for t in THINGS:
        places = [p for p in PLACES if in_(t, p)]
        if not held(t) and not places:
            return False
        if len(places) > 1 or (held(t) and places):
            return False
        if held(t) and not true["lit(p1)"]:
            return False
    if held("t1") and held("t2"):
        return False
    for p in PLACES:
        lit, opened = true[f"lit({p})"], true[f"open({p})"]
        if lit and not (opened or any(in_(t, p) for t in THINGS)):
            return False
        if opened and not lit and not ((held("t1") and not held("t2")) or in_("t2", p)):
            return False
    return True
