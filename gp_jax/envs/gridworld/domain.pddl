; Gridworld: an agent in two rooms joined by a lockable door, a lockable chest,
; two keys and a trophy (after Migimatsu & Bohg, ICRA 2022, Sec. V-A).
;
;
; Actions: enter, goto, pick, place, open, close, unlock, lock, and, as in the
; paper's own domain, failed attempts that change nothing (enter-fail,
; pick-fail, open-fail, close-fail, unlock-fail, lock-fail). The failed
; attempts matter for learning from partial labels: without them every label of
; closed(door) or in(x, room) comes from a scene where the agent stands at the
; door or the thing, and a classifier learns that coincidence.
;
; reachable(x) means the agent can touch x: x is held, or x is the one place the
; agent stands at (a thing on the floor of the agent's room, the chest, or the
; door), or x lies in the open chest the agent stands at. The axioms below state
; exactly that (together with "one place per thing"), and every action's effects
; keep all of them true: applying an action to a complete state that satisfies
; the axioms yields a state that satisfies them.
(define (domain gridworld)
  (:requirements :strips :typing :equality :negative-preconditions
    :disjunctive-preconditions :quantified-preconditions :conditional-effects
    :domain-axioms)
  (:types
    location lockable movable actor gripper - object
    container portal - lockable)
  (:constants
    agent - actor
    hand - gripper)
  (:predicates
    (reachable ?x - (either movable lockable))
    (closed ?x - lockable)
    (locked ?x - lockable)
    (in ?x - (either movable lockable actor) ?p - (either location container gripper))
    (connects ?d - portal ?r1 - location ?r2 - location)
    (matches ?k - movable ?l - lockable))

  ; Walk through an open door into the next room; the agent ends up at the door.
  (:action enter
    :parameters (?r - location ?d - portal)
    :precondition (and
      (not (in agent ?r))
      (not (closed ?d))
      (exists (?from - location)
        (and (in agent ?from) (connects ?d ?from ?r))))
    :effect (and
      (in agent ?r)
      (forall (?from - location)
        (when (not (= ?from ?r)) (not (in agent ?from))))
      (reachable ?d)
      (forall (?l - lockable)
        (when (not (= ?l ?d)) (not (reachable ?l))))
      (forall (?m - movable)
        (when (not (in ?m hand)) (not (reachable ?m))))))

  ; Walk up to a thing on the floor of the agent's room ?r, the chest or the door.
  (:action goto
    :parameters (?x - (either movable lockable) ?r - location)
    :precondition (and
      (not (reachable ?x))
      (in agent ?r)
      (in ?x ?r))
    :effect (and
      (reachable ?x)
      ; Everything else the agent was at is left behind, except what it holds.
      (forall (?l - lockable)
        (when (not (= ?l ?x)) (not (reachable ?l))))
      (forall (?m - movable)
        (when (and
                (not (= ?m ?x))
                (not (in ?m hand))
                (forall (?c - container)
                  (or (not (= ?c ?x)) (not (in ?m ?c)) (closed ?c))))
          (not (reachable ?m))))
      ; At an open chest, its contents come within reach.
      (forall (?c - container ?y - movable)
        (when (and (= ?c ?x) (in ?y ?c) (not (closed ?c)))
          (reachable ?y)))))

  ; Take a reachable thing from the floor or from the open chest; the hand must be empty.
  (:action pick
    :parameters (?m - movable ?p - (either location container))
    :precondition (and
      (reachable ?m)
      (in ?m ?p)
      (forall (?o - movable) (not (in ?o hand))))
    :effect (and
      (not (in ?m ?p))
      (in ?m hand)))

  ; Put the held thing down on the floor (the agent then stands at it) or into
  ; the open chest the agent stands at.
  (:action place
    :parameters (?m - movable ?p - (either location container))
    :precondition (and
      (in ?m hand)
      (or
        (exists (?r - location) (and (= ?r ?p) (in agent ?r)))
        (exists (?c - container) (and (= ?c ?p) (reachable ?c) (not (closed ?c))))))
    :effect (and
      (not (in ?m hand))
      (in ?m ?p)
      (forall (?y - (either movable lockable))
        (when (and (location ?p) (not (= ?y ?m)))
          (not (reachable ?y))))))

  ; Open a reachable, closed, unlocked door or chest with an empty hand.
  (:action open
    :parameters (?l - lockable)
    :precondition (and
      (reachable ?l)
      (closed ?l)
      (not (locked ?l))
      (forall (?o - movable) (not (in ?o hand))))
    :effect (and
      (not (closed ?l))
      (forall (?c - container ?y - movable)
        (when (and (= ?c ?l) (in ?y ?c))
          (reachable ?y)))))

  ; Close a reachable open door or chest with an empty hand.
  (:action close
    :parameters (?l - lockable)
    :precondition (and
      (reachable ?l)
      (not (closed ?l))
      (forall (?o - movable) (not (in ?o hand))))
    :effect (and
      (closed ?l)
      (forall (?c - container ?y - movable)
        (when (and (= ?c ?l) (in ?y ?c))
          (not (reachable ?y))))))

  ; Unlock a reachable locked door or chest with the matching key in hand.
  (:action unlock
    :parameters (?l - lockable ?k - movable)
    :precondition (and
      (reachable ?l)
      (locked ?l)
      (in ?k hand)
      (matches ?k ?l))
    :effect (not (locked ?l)))

  ; Lock a reachable closed door or chest with the matching key in hand.
  (:action lock
    :parameters (?l - lockable ?k - movable)
    :precondition (and
      (reachable ?l)
      (closed ?l)
      (not (locked ?l))
      (in ?k hand)
      (matches ?k ?l))
    :effect (locked ?l))

  ; --- Failed attempts (as in the paper's domain) ----------------------------
  ; Nothing changes, but each attempt shows a state the successful action never
  ; does: a closed door walked into from anywhere in the room, a thing out of
  ; reach where it lies, a lock tried with the wrong key.

  (:action enter-fail
    :parameters (?r - location ?d - portal)
    :precondition (and
      (not (in agent ?r))
      (closed ?d)
      (exists (?from - location)
        (and (in agent ?from) (connects ?d ?from ?r))))
    :effect (and))

  (:action pick-fail
    :parameters (?m - movable ?p - (either location container))
    :precondition (and
      (not (reachable ?m))
      (in ?m ?p)
      (forall (?o - movable) (not (in ?o hand))))
    :effect (and))

  (:action open-fail
    :parameters (?l - lockable)
    :precondition (and
      (not (reachable ?l))
      (closed ?l)
      (not (locked ?l))
      (forall (?o - movable) (not (in ?o hand))))
    :effect (and))

  (:action close-fail
    :parameters (?l - lockable)
    :precondition (and
      (not (reachable ?l))
      (not (closed ?l))
      (forall (?o - movable) (not (in ?o hand))))
    :effect (and))

  (:action unlock-fail
    :parameters (?l - lockable ?k - movable)
    :precondition (and
      (reachable ?l)
      (locked ?l)
      (in ?k hand)
      (not (matches ?k ?l)))
    :effect (and))
  (:action lock-fail
    :parameters (?l - lockable ?k - movable)
    :precondition (and
      (reachable ?l)
      (closed ?l)
      (not (locked ?l))
      (in ?k hand)
      (not (matches ?k ?l)))
    :effect (and))

  ; --- State constraints -----------------------------------------------------

  ; Every thing is somewhere: on a floor, in a container or in the hand (with "in at
  ; most one place" below: in exactly one).
  (:axiom
    :vars (?m - movable)
    :context (and)
    :implies (exists (?p - (either location container gripper)) (in ?m ?p)))

  ; The agent is in a room (with "in at most one place" below: in exactly one).
  (:axiom
    :vars (?a - actor)
    :context (and)
    :implies (exists (?r - location) (in ?a ?r)))

  ; The hand holds at most one thing.
  (:axiom
    :vars (?a - movable ?b - movable)
    :context (and (in ?a hand) (not (= ?a ?b)))
    :implies (not (in ?b hand)))

  ; A thing (or the agent) is in at most one place.
  (:axiom
    :vars (?x - (either movable container actor)
           ?p - (either location container gripper)
           ?q - (either location container gripper))
    :context (and (in ?x ?p) (not (= ?p ?q)) (not (= ?x ?p)) (not (= ?x ?q)))
    :implies (not (in ?x ?q)))

  ; Only a closed thing can be locked.
  (:axiom
    :vars (?l - lockable)
    :context (locked ?l)
    :implies (closed ?l))
  (:axiom
    :vars (?l - lockable)
    :context (not (closed ?l))
    :implies (not (locked ?l)))

  ; What the agent holds is within reach.
  (:axiom
    :vars (?m - movable)
    :context (in ?m hand)
    :implies (reachable ?m))
  (:axiom
    :vars (?m - movable)
    :context (not (reachable ?m))
    :implies (not (in ?m hand)))

  ; Only things in the agent's room are within reach.
  (:axiom
    :vars (?x - (either movable container) ?r - location)
    :context (and (reachable ?x) (in ?x ?r))
    :implies (in agent ?r))
  (:axiom
    :vars (?x - (either movable container) ?r - location)
    :context (and (in ?x ?r) (not (in agent ?r)))
    :implies (not (reachable ?x)))

  ; A thing in a container is within reach only at the open container.
  (:axiom
    :vars (?m - movable ?c - container)
    :context (and (reachable ?m) (in ?m ?c))
    :implies (and (reachable ?c) (not (closed ?c))))
  (:axiom
    :vars (?m - movable ?c - container)
    :context (and (in ?m ?c) (closed ?c))
    :implies (not (reachable ?m)))
  (:axiom
    :vars (?m - movable ?c - container)
    :context (and (in ?m ?c) (not (reachable ?c)))
    :implies (not (reachable ?m)))

  ; At an open container, everything in it is within reach.
  (:axiom
    :vars (?m - movable ?c - container)
    :context (and (reachable ?c) (not (closed ?c)) (in ?m ?c))
    :implies (reachable ?m))

  ; The agent stands at one place at most: of two things on the floor (the door
  ; counts as on the floor of both rooms), at most one is within reach.
  (:axiom
    :vars (?x - (either movable lockable) ?y - (either movable lockable)
           ?r - location ?q - location)
    :context (and (reachable ?x) (in ?x ?r) (in ?y ?q) (not (= ?x ?y)))
    :implies (not (reachable ?y)))

  ; A key fits one lock, and a lock takes one key.
  (:axiom
    :vars (?k - movable ?l - lockable ?m - lockable)
    :context (and (matches ?k ?l) (not (= ?l ?m)))
    :implies (not (matches ?k ?m)))
  (:axiom
    :vars (?k - movable ?j - movable ?l - lockable)
    :context (and (matches ?k ?l) (not (= ?k ?j)))
    :implies (not (matches ?j ?l)))

  ; A door that connects two rooms sits in the wall between them, in both, and
  ; is never carried or put away.
  (:axiom
    :vars (?d - portal ?r - location ?q - location)
    :context (connects ?d ?r ?q)
    :implies (and (connects ?d ?q ?r) (in ?d ?r) (in ?d ?q)))
  (:axiom
    :vars (?d - portal ?r - location ?q - location ?c - (either container gripper))
    :context (connects ?d ?r ?q)
    :implies (not (in ?d ?c))))
