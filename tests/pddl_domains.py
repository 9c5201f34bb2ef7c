"""Small PDDL domains written for the label tests (brute force must stay cheap: N <= 12)."""

from __future__ import annotations

import itertools


def typed_calls(pddl) -> list[str]:
    """Full grounding: every call whose arguments fit the parameter types (also those
    `action_calls` drops as unsatisfiable)."""
    out = []
    for a in pddl.actions.values():
        for args in itertools.product(*(pddl.objects_of(t) for _, t in a.parameters)):
            out.append(f"{a.name}({', '.join(args)})" if args else a.name)
    return out


SWITCHES_DOMAIN = """
; forall / exists / when / imply / or / =, no axioms, untyped
(define (domain switches)
  (:requirements :strips :negative-preconditions :disjunctive-preconditions
                 :quantified-preconditions :conditional-effects :equality)
  (:predicates (on ?x) (lit ?x) (wired ?x ?y))
  (:action toggle
    :parameters (?x)
    :precondition (or (on ?x) (exists (?y) (wired ?y ?x)))
    :effect (and (when (on ?x) (not (on ?x)))
                 (when (not (on ?x)) (on ?x))
                 (forall (?y) (when (wired ?x ?y) (lit ?y)))))
  (:action reset
    :parameters ()
    :precondition (forall (?x) (imply (lit ?x) (on ?x)))
    :effect (forall (?x) (and (not (lit ?x)) (not (on ?x)))))
  (:action wire
    :parameters (?x ?y)
    :precondition (and (not (= ?x ?y)) (not (wired ?x ?y)) (not (wired ?y ?x)))
    :effect (and (wired ?x ?y) (when (lit ?x) (and (lit ?y) (not (on ?y)))))))
"""

SWITCHES_PROBLEM = """
(define (problem three) (:domain switches) (:objects a b c) (:init (on a)) (:goal (lit c)))
"""

KITCHEN_DOMAIN = """
; state-constraint axioms; every effect keeps a state that satisfies them
(define (domain kitchen)
  (:requirements :strips :typing :negative-preconditions :disjunctive-preconditions
                 :quantified-preconditions :conditional-effects :equality :domain-axioms)
  (:types sth - object box - sth)
  (:constants hand - object)
  (:predicates (in ?x - sth ?y - object) (touching ?x - object ?y - object)
               (open ?c - box) (closed ?c - box))
  (:action pick
    :parameters (?x - sth)
    :precondition (and (not (in ?x hand)) (forall (?y - sth) (not (in ?y hand)))
                       (forall (?c - box) (imply (in ?x ?c) (open ?c))))
    :effect (and (in ?x hand) (touching ?x hand) (touching hand ?x)
                 (forall (?y - sth) (not (in ?x ?y)))))
  (:action place
    :parameters (?x - sth ?c - box)
    :precondition (and (in ?x hand) (open ?c) (not (= ?x ?c)))
    :effect (and (not (in ?x hand)) (in ?x ?c) (touching ?x ?c) (touching ?c ?x)
                 (not (touching ?x hand)) (not (touching hand ?x))))
  (:action open
    :parameters (?c - box)
    :precondition (closed ?c)
    :effect (and (not (closed ?c)) (open ?c)))
  (:action close
    :parameters (?c - box)
    :precondition (and (open ?c) (forall (?x - sth) (not (in ?x ?c))))
    :effect (and (closed ?c) (not (open ?c))))
  (:action touch
    :parameters (?x - object ?y - object)
    :precondition (not (= ?x ?y))
    :effect (and (touching ?x ?y) (touching ?y ?x)))
  (:axiom :vars (?x - sth ?y - object)
          :context (in ?x ?y)
          :implies (and (touching ?x ?y) (touching ?y ?x)))
  (:axiom :vars (?x ?y - object) :context (touching ?x ?y) :implies (touching ?y ?x))
  (:axiom :vars (?c - box) :context (open ?c) :implies (not (closed ?c)))
  (:axiom :vars (?c - box) :context (not (open ?c)) :implies (closed ?c))
  (:axiom :vars (?x - sth ?y ?z - object)
          :context (and (in ?x ?y) (not (= ?y ?z)))
          :implies (not (in ?x ?z))))
"""

KITCHEN_PROBLEM = """
(define (problem two) (:domain kitchen) (:objects a - sth b - box) (:init (closed b)))
"""

SHOP_DOMAIN = """
; a type hierarchy, either types, a constant, a type name used as a predicate
(define (domain shop)
  (:requirements :strips :typing :negative-preconditions :conditional-effects
                 :quantified-preconditions)
  (:types item tool - object fruit - item)
  (:constants knife - tool)
  (:predicates (held ?x - (either item tool)) (cut ?f - fruit) (clean ?t - tool)
               (ontable ?x - item))
  (:action grab
    :parameters (?x - (either item tool))
    :precondition (and (not (held ?x)) (forall (?y - object) (not (held ?y))))
    :effect (and (held ?x) (when (item ?x) (not (ontable ?x)))))
  (:action slice
    :parameters (?f - fruit)
    :precondition (and (held knife) (clean knife) (ontable ?f))
    :effect (and (cut ?f) (not (clean knife))))
  (:action wash
    :parameters (?t - tool)
    :precondition (held ?t)
    :effect (clean ?t))
  (:action drop
    :parameters (?x - item)
    :precondition (held ?x)
    :effect (and (not (held ?x)) (ontable ?x))))
"""

SHOP_PROBLEM = """
(define (problem one) (:domain shop) (:objects apple - fruit box - item) (:init (clean knife)))
"""

LOCKS_DOMAIN = """
; static predicates (matches, jammed) that actions reveal; an axiom from static to changeable
(define (domain locks)
  (:requirements :strips :typing :negative-preconditions :equality :domain-axioms
                 :conditional-effects :quantified-preconditions)
  (:types key lock)
  (:predicates (matches ?k - key ?l - lock) (jammed ?l - lock) (locked ?l - lock)
               (held ?k - key))
  (:action grab
    :parameters (?k - key)
    :precondition (not (held ?k))
    :effect (and (held ?k) (forall (?j - key) (when (not (= ?j ?k)) (not (held ?j))))))
  (:action unlock
    :parameters (?l - lock ?k - key)
    :precondition (and (locked ?l) (held ?k) (matches ?k ?l))
    :effect (not (locked ?l)))
  (:action unlock-fail
    :parameters (?l - lock ?k - key)
    :precondition (and (locked ?l) (held ?k) (not (matches ?k ?l)))
    :effect (and))
  (:action lock
    :parameters (?l - lock ?k - key)
    :precondition (and (not (locked ?l)) (not (jammed ?l)) (held ?k) (matches ?k ?l))
    :effect (locked ?l))
  (:action lock-fail
    :parameters (?l - lock)
    :precondition (and (not (locked ?l)) (jammed ?l))
    :effect (and))
  (:axiom :vars (?k - key ?l ?m - lock)
          :context (and (matches ?k ?l) (not (= ?l ?m))) :implies (not (matches ?k ?m)))
  (:axiom :vars (?k ?j - key ?l - lock)
          :context (and (matches ?k ?l) (not (= ?k ?j))) :implies (not (matches ?j ?l)))
  (:axiom :vars (?l - lock) :context (jammed ?l) :implies (not (locked ?l)))
  (:axiom :vars (?j ?k - key) :context (and (held ?j) (not (= ?j ?k))) :implies (not (held ?k))))
"""

LOCKS_PROBLEM = """
(define (problem two) (:domain locks) (:objects k1 k2 - key l1 l2 - lock) (:init))
"""

KITCHEN = (KITCHEN_DOMAIN, KITCHEN_PROBLEM)
LOCKS = (LOCKS_DOMAIN, LOCKS_PROBLEM)

ALL = {
    "switches": (SWITCHES_DOMAIN, SWITCHES_PROBLEM),
    "kitchen": (KITCHEN_DOMAIN, KITCHEN_PROBLEM),
    "shop": (SHOP_DOMAIN, SHOP_PROBLEM),
}

WIRES_DOMAIN = """
; PDDL 2.2 derived predicates: recursive `powered`, and `dark` by negation on a lower stratum
(define (domain wires)
  (:requirements :strips :typing :negative-preconditions :derived-predicates
                 :existential-preconditions :disjunctive-preconditions)
  (:types node)
  (:predicates (edge ?x ?y - node) (can-link ?x ?y - node) (source ?x - node)
               (broken ?x - node) (powered ?x - node) (dark ?x - node))
  (:derived (powered ?x - node)
    (or (source ?x) (exists (?y - node) (and (edge ?y ?x) (powered ?y) (not (broken ?y))))))
  (:derived (dark ?x) (not (powered ?x)))
  (:action connect :parameters (?x ?y - node)
    :precondition (and (can-link ?x ?y) (not (edge ?x ?y))) :effect (edge ?x ?y))
  (:action break :parameters (?x - node) :precondition (powered ?x) :effect (broken ?x))
  (:action fix :parameters (?x - node) :precondition (and (broken ?x) (dark ?x))
    :effect (not (broken ?x))))
"""

WIRES_PROBLEM = """
(define (problem three) (:domain wires) (:objects n1 n2 n3 - node)
  (:init (source n1) (edge n1 n2) (can-link n2 n3) (can-link n3 n1))
  (:goal (and (powered n3) (broken n3))))
"""

ROADS_DOMAIN = """
; :action-costs with a static cost table and a constant cost
(define (domain roads)
  (:requirements :strips :typing :action-costs)
  (:types place)
  (:predicates (at ?p - place) (road ?a ?b - place))
  (:functions (total-cost) - number (road-length ?a ?b - place) - number)
  (:action drive :parameters (?a ?b - place)
    :precondition (and (at ?a) (road ?a ?b))
    :effect (and (not (at ?a)) (at ?b) (increase (total-cost) (road-length ?a ?b))))
  (:action fly :parameters (?a ?b - place)
    :precondition (at ?a)
    :effect (and (not (at ?a)) (at ?b) (increase (total-cost) 10))))
"""

ROADS_PROBLEM = """
(define (problem four) (:domain roads) (:objects p1 p2 p3 p4 - place)
  (:init (at p1) (road p1 p2) (road p2 p3) (road p3 p4) (road p1 p3)
         (= (road-length p1 p2) 2) (= (road-length p2 p3) 2) (= (road-length p3 p4) 3)
         (= (road-length p1 p3) 5) (= (total-cost) 0))
  (:goal (at p4)) (:metric minimize (total-cost)))
"""

WIRES = (WIRES_DOMAIN, WIRES_PROBLEM)
ROADS = (ROADS_DOMAIN, ROADS_PROBLEM)
