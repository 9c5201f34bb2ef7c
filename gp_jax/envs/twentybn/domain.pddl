; The 20BN (Something-Something v2) domain of gp_jax: our own modelling of the
; 174 SSv2 templates (172 modelled, one action each; 102 and 144 excluded, see
; gp_jax/envs/twentybn/templates.py). Objects: the constant `hand` and the
; problem's a, b, c (the template slots in order, Something-Else boxes 0000,
; 0001, 0002). Image-relative words: left/right/high/low are where a thing is
; in the frame, close/far its distance to the camera, visible whether it can be
; seen (volatile: nothing carries it from the pre image to the post image).
;
; Parameter types decide which predicates take the hand: touching, in (as the
; container: `in(a, hand)` = a is held), visible and the six image positions
; (close, far, high, low, left, right) do; everything else is about things
; (`sth`). Over hand, a, b, c without repeated arguments that gives 151
; propositions: 25 unary predicates, 7 of them over all 4 objects (28) and 18
; over a, b, c (54); 8 binary predicates over ordered pairs of things (48);
; in over (thing, object) (9); touching over ordered pairs of objects (12).
;
; Axioms are state constraints; the label engine uses them in both directions
; (`in(a, b) -> touching(a, b)` also gives `not touching(a, b) -> not in(a, b)`).
(define (domain twentybn)
  (:requirements :strips :typing :equality :negative-preconditions
                 :disjunctive-preconditions :quantified-preconditions
                 :conditional-effects :domain-axioms :non-deterministic)
  (:types sth - object)
  (:constants hand - object)
  (:predicates
    ; static properties of a thing
    (is-bendable ?a - sth)
    (is-fluid ?a - sth)       ; liquid, powder, grains: no shape of its own
    (is-holdable ?a - sth)
    (is-rigid ?a - sth)
    (is-tearable ?a - sth)
    ; relations and states
    (above ?a - sth ?b - sth)     ; a is over b
    (attached ?a - sth ?b - sth)
    (behind ?a - sth ?b - sth)    ; a is behind b, seen from the camera
    (broken ?a - sth)
    (close ?a - object)           ; near the camera
    (closed ?a - sth)
    (deformed ?a - sth)
    (empty ?a - sth)
    (far ?a - object)             ; far from the camera
    (fits ?a - sth ?b - sth)      ; a fits into b
    (folded ?a - sth)
    (has-hole ?a - sth)
    (high ?a - object)            ; in the upper part of the frame
    (in ?a - sth ?b - object)     ; in(a, hand): a is held
    (infront ?a - sth ?b - sth)
    (left ?a - object)            ; in the left part of the frame
    (low ?a - object)
    (nextto ?a - sth ?b - sth)
    (on ?a - sth ?b - sth)
    (onsurface ?a - sth)          ; resting on the table or the surface the video is about
    (open ?a - sth)
    (right ?a - object)
    (stacked ?a - sth)            ; a is a stack (of things like a)
    (stretched ?a - sth)
    (torn ?a - sth)
    (touching ?a - object ?b - object)
    (twisted ?a - sth)
    (under ?a - sth ?b - sth)     ; a is beneath b
    (upright ?a - sth)
    (visible ?a - object))

  ; ---------------------------------------------------------------- axioms
  ; touching is symmetric
  (:axiom :vars (?x - object ?y - object)
    :context (touching ?x ?y) :implies (touching ?y ?x))
  ; what is in something touches it; what is held touches the hand
  (:axiom :vars (?x - sth ?y - object)
    :context (in ?x ?y) :implies (touching ?x ?y))
  ; only holdable things are held; a held thing is not on or in another thing.
  ; It may still rest on the table (grasped there, before it is lifted).
  (:axiom :vars (?x - sth)
    :context (in ?x hand) :implies (is-holdable ?x))
  (:axiom :vars (?x - sth ?y - sth)
    :context (in ?x hand) :implies (and (not (in ?x ?y)) (not (on ?x ?y))))
  ; the hand in view is the filmer's (or a helper's at the table): within arm's
  ; reach of the camera, never far from it
  (:axiom :vars () :context (visible hand) :implies (not (far hand)))
  ; a hand that touches something in the video is seen
  (:axiom :vars (?x - sth)
    :context (touching ?x hand) :implies (visible hand))
  ; the hand reaches nothing far from the camera, and is itself near what it touches
  (:axiom :vars (?x - sth)
    :context (touching ?x hand) :implies (and (not (far ?x)) (not (far hand))))
  ; the hand is where the thing it touches is: the same part of the frame, as near
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (high ?x)) :implies (high hand))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (high hand)) :implies (high ?x))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (low ?x)) :implies (low hand))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (low hand)) :implies (low ?x))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (left ?x)) :implies (left hand))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (left hand)) :implies (left ?x))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (right ?x)) :implies (right hand))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (right hand)) :implies (right ?x))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (close ?x)) :implies (close hand))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (close hand)) :implies (close ?x))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (far ?x)) :implies (far hand))
  (:axiom :vars (?x - sth) :context (and (touching ?x hand) (far hand)) :implies (far ?x))
  ; what is in, on or touches a thing is as far from the camera as that thing
  (:axiom :vars (?x - sth ?y - sth)
    :context (and (in ?x ?y) (not (far ?y))) :implies (not (far ?x)))
  (:axiom :vars (?x - sth ?y - sth)
    :context (and (on ?x ?y) (not (far ?y))) :implies (not (far ?x)))
  (:axiom :vars (?x - sth ?y - sth)
    :context (and (touching ?x ?y) (not (far ?y))) :implies (not (far ?x)))
  ; containment: one way, only what fits, not also on it; a container with
  ; something in it is not empty (empty is derived: never carried by the frame rule)
  (:axiom :vars (?x - sth ?y - sth)
    :context (in ?x ?y)
    :implies (and (not (in ?y ?x)) (fits ?x ?y) (not (on ?x ?y)) (not (empty ?y))))
  (:axiom :vars (?x - sth ?y - sth)
    :context (fits ?x ?y) :implies (not (fits ?y ?x)))
  ; what is in another thing does not rest on the table itself. (Not so for on:
  ; the thing a is on is often the table, the floor or the bed.)
  (:axiom :vars (?x - sth ?y - sth)
    :context (in ?x ?y) :implies (not (onsurface ?x)))
  ; on: above and touching
  (:axiom :vars (?x - sth ?y - sth)
    :context (on ?x ?y) :implies (and (above ?x ?y) (touching ?x ?y)))
  ; The spatial relations name the one way two things stand, as the templates'
  ; words do: in, on (and above), behind / in front, next to exclude each other.
  (:axiom :vars (?x - sth ?y - sth)
    :context (in ?x ?y)
    :implies (and (not (above ?x ?y)) (not (behind ?x ?y))
                  (not (behind ?y ?x)) (not (nextto ?x ?y))))
  (:axiom :vars (?x - sth ?y - sth)
    :context (above ?x ?y)
    :implies (and (not (behind ?x ?y)) (not (behind ?y ?x)) (not (nextto ?x ?y))))
  (:axiom :vars (?x - sth ?y - sth)
    :context (behind ?x ?y) :implies (not (nextto ?x ?y)))
  ; above and under are inverse, and one way
  (:axiom :vars (?x - sth ?y - sth)
    :context (above ?x ?y) :implies (and (under ?y ?x) (not (above ?y ?x))))
  (:axiom :vars (?x - sth ?y - sth)
    :context (under ?x ?y) :implies (above ?y ?x))
  ; behind and in front are inverse, and one way
  (:axiom :vars (?x - sth ?y - sth)
    :context (behind ?x ?y) :implies (and (infront ?y ?x) (not (behind ?y ?x))))
  (:axiom :vars (?x - sth ?y - sth)
    :context (infront ?x ?y) :implies (behind ?y ?x))
  ; next to is symmetric
  (:axiom :vars (?x - sth ?y - sth)
    :context (nextto ?x ?y) :implies (nextto ?y ?x))
  ; attached is symmetric and touching
  (:axiom :vars (?x - sth ?y - sth)
    :context (attached ?x ?y)
    :implies (and (attached ?y ?x) (touching ?x ?y) (not (is-fluid ?x))))
  ; opposites
  (:axiom :vars (?x - sth)
    :context (open ?x) :implies (not (closed ?x)))
  (:axiom :vars (?x - object)
    :context (close ?x) :implies (not (far ?x)))
  (:axiom :vars (?x - object)
    :context (high ?x) :implies (not (low ?x)))
  (:axiom :vars (?x - object)
    :context (left ?x) :implies (not (right ?x)))
  ; states that tell static properties
  (:axiom :vars (?x - sth)
    :context (torn ?x) :implies (is-tearable ?x))
  (:axiom :vars (?x - sth)
    :context (folded ?x) :implies (and (is-bendable ?x) (not (is-rigid ?x))))
  (:axiom :vars (?x - sth)
    :context (deformed ?x) :implies (is-bendable ?x))
  (:axiom :vars (?x - sth)
    :context (stretched ?x) :implies (not (is-rigid ?x)))
  ; what the hand can tear does not keep its shape. (Not so for bending: pencils
  ; and sticks bend a little, then snap; nor does twisting tell: caps and lids.)
  (:axiom :vars (?x - sth)
    :context (is-tearable ?x) :implies (not (is-rigid ?x)))
  ; a rigid thing keeps its shape: it is not folded, stretched, torn or twisted
  (:axiom :vars (?x - sth)
    :context (is-rigid ?x)
    :implies (and (not (folded ?x)) (not (stretched ?x)) (not (torn ?x)) (not (twisted ?x))))
  ; a fluid has no shape of its own: none of the shape properties and states
  (:axiom :vars (?x - sth)
    :context (is-fluid ?x)
    :implies (and (not (is-rigid ?x)) (not (is-holdable ?x)) (not (is-bendable ?x))
                  (not (is-tearable ?x)) (not (open ?x)) (not (closed ?x))
                  (not (upright ?x)) (not (stacked ?x)) (not (empty ?x))
                  (not (broken ?x)) (not (twisted ?x)) (not (stretched ?x))
                  (not (deformed ?x))))

  ; ---------------------------------------------------------------- actions
  ; One action per SSv2 template, parameters in slot order. "Pretending" and
  ; "failing" actions have the real action's preconditions and effects that
  ; state what stays as it was.

  ; 0 Approaching [something] with your camera
  (:action approach-with-camera
    :parameters (?a - sth)
    :precondition (and (visible ?a) (not (close ?a)) (not (touching ?a hand)))
    :effect (and (close ?a) (visible ?a)))

  ; 1 Attaching [something] to [something]
  (:action attach-to
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (attached ?a ?b)) (visible ?a) (visible ?b) (visible hand))
    :effect (and (attached ?a ?b) (oneof (in ?a hand) (not (in ?a hand)))
                 (visible ?a) (visible ?b)))

  ; 2 Bending [something] so that it deforms
  (:action bend-deform
    :parameters (?a - sth)
    :precondition (and (is-bendable ?a) (in ?a hand) (not (deformed ?a)) (not (broken ?a))
      (visible ?a) (visible hand))
    :effect (and (deformed ?a) (in ?a hand) (visible ?a) (visible hand)))

  ; 3 Bending [something] until it breaks
  (:action bend-break
    :parameters (?a - sth)
    :precondition (and (is-bendable ?a) (in ?a hand) (not (broken ?a)) (visible ?a) (visible hand))
    :effect (and (broken ?a) (in ?a hand) (visible ?a) (visible hand)))

  ; 4 Burying [something] in [something]
  (:action bury-in
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (not (= ?a ?b))
      (not (is-rigid ?b)) (not (in ?a ?b)) (visible ?a) (visible ?b) (visible hand))
    :effect (and (in ?a ?b) (not (in ?a hand)) (not (touching ?a hand)) (not (touching hand ?a))
                 (visible ?b)))

  ; 5 Closing [something]
  (:action close
    :parameters (?a - sth)
    :precondition (and (touching ?a hand) (not (far ?a)) (open ?a) (visible ?a) (visible hand))
    :effect (and (oneof (touching ?a hand) (not (touching ?a hand))) (visible hand) (closed ?a) (not (open ?a)) (visible ?a)))

  ; 6 Covering [something] with [something]
  (:action cover-with
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?a)) (not (far ?a)) (not (= ?a ?b))
      (in ?b hand) (not (touching ?a ?b)) (not (touching ?a hand)) (visible ?a) (visible hand))
    ; a cup or box over a small thing need not touch it, a cloth does; lids and
    ; partial covers leave a in view
    :effect (and (above ?b ?a) (oneof (touching ?a ?b) (not (touching ?a ?b)))
                 (not (in ?b hand)) (not (touching ?b hand)) (not (touching hand ?b))
                 (visible ?b)))

  ; 7 Digging [something] out of [something]
  (:action dig-out-of
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (not (= ?a ?b))
      (in ?a ?b) (not (is-rigid ?b)) (visible ?b) (visible hand))
    :effect (and (not (in ?a ?b)) (not (touching ?a ?b)) (in ?a hand)
                 (visible ?a) (visible ?b)))

  ; 8 Dropping [something] behind [something]
  (:action drop-behind
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (in ?b hand)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (far ?a)) (onsurface ?a) (behind ?a ?b) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?b)))

  ; 9 Dropping [something] in front of [something]
  (:action drop-infront
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (in ?b hand)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (far ?a)) (onsurface ?a) (infront ?a ?b) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))
                 (visible ?a) (visible ?b)))

  ; 10 Dropping [something] into [something]
  (:action drop-into
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (in ?b hand)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (above ?a ?b) (not (in ?a ?b)) (not (touching ?a ?b)) (fits ?a ?b)
      (not (closed ?b)) (visible ?a) (visible ?b))
    :effect (and (not (attached ?a ?b)) (not (far ?a)) (in ?a ?b) (not (above ?a ?b)) (not (empty ?b))
                 (not (in ?a hand)) (not (touching ?a hand)) (not (touching hand ?a)) (visible ?b)))

  ; 11 Dropping [something] next to [something]
  (:action drop-nextto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (in ?b hand)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (far ?a)) (onsurface ?a) (nextto ?a ?b) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))
                 (visible ?a) (visible ?b)))

  ; 12 Dropping [something] onto [something]
  (:action drop-onto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (in ?b hand)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (above ?a ?b) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (attached ?a ?b)) (not (far ?a)) (on ?a ?b) (not (in ?a hand)) (not (touching ?a hand)) (not (touching hand ?a))
                 (visible ?a) (visible ?b)))

  ; 13 Failing to put [something] into [something] because [something] does not fit
  ; (the third slot names the thing that does not fit again: nothing is said of it)
  (:action fail-put-into
    :parameters (?a - sth ?b - sth ?c - sth)
    :precondition (and (not (is-fluid ?b)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b)) (not (= ?a ?c)) (not (= ?b ?c))
      (in ?a hand) (not (fits ?a ?b)) (visible ?a) (visible ?b) (visible hand))
    :effect (and (oneof (touching ?a ?b) (not (touching ?a ?b))) (not (in ?a ?b)) (in ?a hand) (visible ?a) (visible ?b)))

  ; 14 Folding [something]
  (:action fold
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (touching ?a hand) (not (far ?a)) (not (folded ?a)) (visible ?a) (visible hand))
    :effect (and (visible hand) (folded ?a) (visible ?a)))

  ; 15 Hitting [something] with [something]
  (:action hit-with
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?a)) (not (far ?a)) (not (far ?b)) (not (= ?a ?b))
      (in ?b hand) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (in ?b hand) (visible ?a) (visible ?b)))

  ; 16 Holding [something]
  (:action hold
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a) (visible hand))
    :effect (and (in ?a hand) (visible ?a) (visible hand)))

  ; 17 Holding [something] behind [something]
  (:action hold-behind
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (behind ?a ?b) (not (touching ?a ?b)) (visible ?b))
    :effect (and (in ?a hand) (behind ?a ?b) (visible ?b)))

  ; 18 Holding [something] in front of [something]
  (:action hold-infront
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (infront ?a ?b) (not (touching ?a ?b)) (visible ?a) (visible hand))
    :effect (and (in ?a hand) (infront ?a ?b) (visible ?a) (visible hand)))

  ; 19 Holding [something] next to [something]
  (:action hold-nextto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (nextto ?a ?b) (visible ?a) (visible ?b) (visible hand))
    :effect (and (in ?a hand) (nextto ?a ?b) (visible ?a) (visible ?b) (visible hand)))

  ; 20 Holding [something] over [something]
  (:action hold-over
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (above ?a ?b) (not (touching ?a ?b)) (visible ?a) (visible ?b) (visible hand))
    :effect (and (in ?a hand) (above ?a ?b) (visible ?a) (visible ?b) (visible hand)))

  ; 21 Laying [something] on the table on its side, not upright
  (:action lay-on-side
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a))
    :effect (and (not (far ?a)) (onsurface ?a) (not (upright ?a)) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))
                 (visible ?a)))

  ; 22 Letting [something] roll along a flat surface
  (:action let-roll-along
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (onsurface ?a) (touching ?a hand) (visible ?a))
    :effect (and (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))))

  ; 23 Letting [something] roll down a slanted surface
  (:action let-roll-down
    :parameters (?a - sth)
    ; held at the top of the slope: a board, a book or a lid, not the table
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (touching ?a hand) (visible ?a))
    ; and ends at the foot of the slope, on the table or the floor
    :effect (and (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand)) (not (touching hand ?a))))

  ; 24 Letting [something] roll up a slanted surface, so it rolls back down
  (:action let-roll-up
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (onsurface ?a) (touching ?a hand) (visible ?a))
    :effect (and (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))))

  ; 25 Lifting a surface with [something] on it but not enough for it to slide down
  (:action lift-surface-no-slide
    :parameters (?a - sth)
    ; the surface lifted is a thing (a book, a board, a tray): a rests on it, not on the table
    :precondition (and (not (is-fluid ?a)) (not (far ?a)) (not (touching ?a hand)) (visible ?a)
                       (visible hand))
    :effect (and (visible hand) (not (touching ?a hand)) (not (touching hand ?a)) (visible ?a)))

  ; 26 Lifting a surface with [something] on it until it starts sliding down
  (:action lift-surface-slide
    :parameters (?a - sth)
    ; the surface lifted is a thing (a book, a board, a tray): a rests on it, not on the table
    :precondition (and (not (is-fluid ?a)) (not (far ?a)) (not (touching ?a hand)) (visible ?a)
                       (visible hand))
    :effect (and (visible hand) (not (touching ?a hand)) (not (touching hand ?a)) (visible ?a)))

  ; 27 Lifting [something] up completely without letting it drop down
  (:action lift-up
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (far ?a)) (onsurface ?a) (not (high ?a)) (visible ?a) (visible hand))
    :effect (and (in ?a hand) (not (onsurface ?a)) (oneof (high ?a) (not (high ?a))) (visible ?a) (visible hand)))

  ; 28 Lifting [something] up completely, then letting it drop down
  (:action lift-up-drop
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (is-fluid ?a)) (not (far ?a)) (onsurface ?a) (visible ?a) (visible hand))
    :effect (and (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 29 Lifting [something] with [something] on it
  (:action lift-with-on
    :parameters (?a - sth ?b - sth)
    :precondition (and (onsurface ?a) (in ?a hand) (not (is-fluid ?b)) (not (= ?a ?b))
      (on ?b ?a) (not (touching ?b hand)) (visible ?a) (visible ?b) (visible hand))
    :effect (and (in ?a hand) (on ?b ?a) (not (onsurface ?a)) (not (touching ?b hand))
                 (not (touching hand ?b))
                 (visible ?a) (visible ?b)))

  ; 30 Lifting up one end of [something] without letting it drop down
  (:action lift-end
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (is-fluid ?a)) (not (far ?a)) (onsurface ?a) (visible ?a) (visible hand))
    :effect (and (touching ?a hand) (touching hand ?a) (visible ?a) (visible hand)))

  ; 31 Lifting up one end of [something], then letting it drop down
  (:action lift-end-drop
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (is-fluid ?a)) (not (far ?a)) (onsurface ?a) (visible ?a) (visible hand))
    :effect (and (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 32 Moving away from [something] with your camera
  (:action move-camera-away
    :parameters (?a - sth)
    :precondition (and (visible ?a) (not (far ?a)) (not (touching ?a hand)))
    :effect (and (oneof (far ?a) (not (far ?a))) (visible ?a)))

  ; 33 Moving [part] of [something]
  (:action move-part-of
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (= ?a ?b))
      (attached ?a ?b) (touching ?a hand) (visible ?a) (visible ?b) (visible hand))
    :effect (and (attached ?a ?b) (visible ?a) (visible ?b)))

  ; 34 Moving [something] across a surface until it falls down
  (:action move-across-fall
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (onsurface ?a) (not (is-fluid ?a)) (touching ?a hand) (visible ?a) (visible hand))
    :effect (and (not (far ?a)) 
                 ; it lands on the floor or a table, which onsurface covers
                 (oneof (onsurface ?a) (not (onsurface ?a))) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))))

  ; 35 Moving [something] across a surface without it falling down
  (:action move-across
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (onsurface ?a) (touching ?a hand) (visible ?a) (visible hand))
    :effect (and (visible hand) (onsurface ?a) (visible ?a)))

  ; 36 Moving [something] and [something] away from each other
  (:action move-apart
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (is-holdable ?a) (is-holdable ?b) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (= ?a ?b))
      (nextto ?a ?b) (or (touching ?a hand) (touching ?b hand)) (visible ?a) (visible ?b))
    :effect (and (oneof (nextto ?a ?b) (not (nextto ?a ?b))) (not (touching ?a ?b)) (not (attached ?a ?b))
                 (visible ?a) (visible ?b)))

  ; 37 Moving [something] and [something] closer to each other
  (:action move-together
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (is-holdable ?a) (is-holdable ?b) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (= ?a ?b))
      (not (touching ?a ?b)) (or (touching ?a hand) (touching ?b hand))
      (visible ?a) (visible ?b))
    :effect (and (nextto ?a ?b) (oneof (touching ?a ?b) (not (touching ?a ?b))) (visible ?a) (visible ?b)))

  ; 38 Moving [something] and [something] so they collide with each other
  (:action move-collide
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (is-holdable ?a) (is-holdable ?b) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (= ?a ?b))
      (not (touching ?a ?b)) (or (touching ?a hand) (touching ?b hand)) (visible ?a) (visible ?b))
    :effect (and (not (attached ?a ?b)) (not (in ?a ?b)) (not (in ?b ?a)) (not (on ?a ?b)) (not (on ?b ?a)) (oneof (touching ?a ?b) (not (touching ?a ?b))) (visible ?a) (visible ?b)))

  ; 39 Moving [something] and [something] so they pass each other
  (:action move-pass
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (is-holdable ?a) (is-holdable ?b) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (= ?a ?b))
      (not (touching ?a ?b)) (or (touching ?a hand) (touching ?b hand)) (visible ?a) (visible ?b))
    :effect (and (not (touching ?a ?b)) (visible ?a) (visible ?b)))

  ; 40 Moving [something] away from [something]
  (:action move-away-from
    :parameters (?a - sth ?b - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (far ?b)) (not (= ?a ?b))
      (nextto ?a ?b) (touching ?a hand) (visible ?a) (visible ?b))
    :effect (and (oneof (nextto ?a ?b) (not (nextto ?a ?b))) (not (touching ?a ?b)) (not (attached ?a ?b))
                 (visible ?a) (visible ?b)))

  ; 41 Moving [something] away from the camera
  (:action move-away-from-camera
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (touching ?a hand) (not (far ?a)) (not (far hand)) (visible ?a))
    :effect (and (oneof (touching ?a hand) (not (touching ?a hand))) (not (close ?a)) (not (close hand))
                 (visible ?a)))

  ; 42 Moving [something] closer to [something]
  (:action move-closer-to
    :parameters (?a - sth ?b - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (far ?b)) (not (= ?a ?b))
      (touching ?a hand) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (nextto ?a ?b) (oneof (touching ?a ?b) (not (touching ?a ?b))) (visible ?a) (visible ?b)))

  ; 43 Moving [something] down
  (:action move-down
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (low ?a)) (not (low hand)) (visible ?a))
    :effect (and (not (far ?a)) (oneof (in ?a hand) (not (in ?a hand))) (oneof (low ?a) (not (low ?a))) (visible ?a)))

  ; 44 Moving [something] towards the camera
  (:action move-towards-camera
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (touching ?a hand) (not (close ?a)) (not (close hand)) (visible ?a))
    :effect (and (touching ?a hand) (touching hand ?a) (close ?a) (close hand) (visible ?a)))

  ; 45 Moving [something] up
  (:action move-up
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (high ?a)) (not (high hand)) (visible ?a))
    :effect (and (in ?a hand) (oneof (high ?a) (not (high ?a))) (visible ?a)))

  ; 46 Opening [something]
  (:action open
    :parameters (?a - sth)
    :precondition (and (touching ?a hand) (not (far ?a)) (closed ?a) (visible ?a) (visible hand))
    :effect (and (oneof (touching ?a hand) (not (touching ?a hand))) (visible hand) (open ?a) (not (closed ?a)) (visible ?a)))

  ; 47 Picking [something] up
  (:action pick-up
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (in ?a hand) (not (onsurface ?a)) (visible ?a) (visible hand)))

  ; 48 Piling [something] up
  (:action pile-up
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (not (stacked ?a)) (visible ?a) (visible hand))
    :effect (and (visible hand) (stacked ?a) (visible ?a)))

  ; 49 Plugging [something] into [something]
  (:action plug-into
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (in ?a ?b)) (not (attached ?a ?b)) (fits ?a ?b) (visible ?b))
    :effect (and (in ?a ?b) (attached ?a ?b) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))
                 (visible ?b)))

  ; 50 Plugging [something] into [something] but pulling it right out as you remove your hand
  (:action plug-into-pull-out
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (in ?a ?b)) (not (attached ?a ?b)) (fits ?a ?b) (visible ?b))
    :effect (and (not (in ?a ?b)) (not (attached ?a ?b)) (in ?a hand) (visible ?b)))

  ; 51 Poking a hole into [some substance]
  (:action poke-hole-substance
    :parameters (?a - sth)
    :precondition (and (not (in ?a hand)) (not (far ?a)) (not (is-rigid ?a)) (not (has-hole ?a)) (visible ?a)
                       (visible hand))
    :effect (and (has-hole ?a) (visible ?a)))

  ; 52 Poking a hole into [something soft]
  (:action poke-hole-soft
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (not (is-rigid ?a)) (not (is-fluid ?a)) (not (has-hole ?a))
      (visible ?a) (visible hand))
    :effect (and (has-hole ?a) (visible ?a)))

  ; 53 Poking a stack of [something] so the stack collapses
  (:action poke-stack-collapse
    :parameters (?a - sth)
    :precondition (and (onsurface ?a) (not (in ?a hand)) (is-holdable ?a) (not (far ?a)) (stacked ?a) (visible ?a) (visible hand))
    :effect (and (not (stacked ?a)) (visible ?a)))

  ; 54 Poking a stack of [something] without the stack collapsing
  (:action poke-stack
    :parameters (?a - sth)
    :precondition (and (onsurface ?a) (not (in ?a hand)) (is-holdable ?a) (not (far ?a)) (stacked ?a) (visible ?a) (visible hand))
    :effect (and (visible hand) (stacked ?a) (visible ?a)))

  ; 55 Poking [something] so it slightly moves
  (:action poke-move
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (visible hand) (onsurface ?a) (not (in ?a hand)) (visible ?a)))

  ; 56 Poking [something] so lightly that it doesn't or almost doesn't move
  (:action poke-lightly
    :parameters (?a - sth)
    :precondition (and (onsurface ?a) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (visible hand) (not (in ?a hand)) (visible ?a)))

  ; 57 Poking [something] so that it falls over
  (:action poke-fall-over
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (upright ?a) (onsurface ?a) (not (in ?a hand)) (visible ?a)
                       (visible hand))
    :effect (and (not (upright ?a)) (onsurface ?a) (not (in ?a hand)) (visible ?a)))

  ; 58 Poking [something] so that it spins around
  (:action poke-spin
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (onsurface ?a) (not (in ?a hand)) (visible ?a)))

  ; 59 Pouring [something] into [something]
  (:action pour-into
    :parameters (?a - sth ?b - sth)
    ; what is poured is a liquid in most videos, grains or pieces (rice, cereal, peas) in
    ; many: no shape of its own as a whole, not held piece by piece, but not a fluid
    :precondition (and (not (far ?a)) (not (far ?b)) (not (= ?a ?b))
      (not (is-rigid ?a)) (not (is-holdable ?a)) (not (is-bendable ?a)) (not (is-tearable ?a)) (not (open ?a)) (not (closed ?a))
      (not (upright ?a)) (not (stacked ?a)) (not (empty ?a)) (not (broken ?a)) (not (twisted ?a))
      (not (stretched ?a)) (not (deformed ?a)) (not (attached ?a ?b))
      (not (is-fluid ?b)) (not (closed ?b)) (visible ?b) (visible hand))
    :effect (and (visible hand) (in ?a ?b) (not (empty ?b)) (visible ?b)))

  ; 60 Pouring [something] into [something] until it overflows
  (:action pour-into-overflow
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?a)) (not (far ?b)) (not (= ?a ?b))
      (is-fluid ?a) (not (is-fluid ?b)) (not (closed ?b)) (visible ?b) (visible hand))
    :effect (and (visible hand) (in ?a ?b) (not (empty ?b)) (visible ?a) (visible ?b)))

  ; 61 Pouring [something] onto [something]
  (:action pour-onto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?a)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b)) (is-fluid ?a) (visible ?b) (visible hand))
    :effect (and (visible hand) (on ?a ?b) (visible ?a) (visible ?b)))

  ; 62 Pouring [something] out of [something]
  (:action pour-out-of
    :parameters (?a - sth ?b - sth)
    ; poured out: liquids, grains, or pieces such as crayons, beads, chips and utensils,
    ; rigid and holdable one by one: no shape of its own as a whole, nothing more
    :precondition (and (not (is-fluid ?b)) (not (= ?a ?b))
      (not (is-bendable ?a)) (not (is-tearable ?a)) (not (open ?a)) (not (closed ?a))
      (not (upright ?a)) (not (stacked ?a)) (not (empty ?a)) (not (broken ?a)) (not (twisted ?a))
      (not (stretched ?a)) (not (deformed ?a)) (not (attached ?a ?b))
      (in ?a ?b) (in ?b hand) (visible ?b))
    ; partial pours leave some of a in b
    :effect (and (not (far ?a)) (oneof (in ?a ?b) (not (in ?a ?b))) (in ?b hand) (visible ?a) (visible ?b)))

  ; 63 Pretending or failing to wipe [something] off of [something]
  (:action pretend-wipe-off
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (far ?a)) (not (= ?a ?b)) (on ?a ?b) (visible ?a)
                       (visible ?b) (visible hand))
    :effect (and (visible hand) (on ?a ?b) (visible ?a) (visible ?b)))

  ; 64 Pretending or trying and failing to twist [something]
  (:action pretend-twist
    :parameters (?a - sth)
    :precondition (and (not (twisted ?a)) (visible ?a) (visible hand))
    :effect (and (visible hand) (not (twisted ?a)) (visible ?a)))

  ; 65 Pretending to be tearing [something that is not tearable]
  (:action pretend-tear
    :parameters (?a - sth)
    ; the slot says "not tearable", but paper, tissues and bags are common: not stated
    :precondition (and (not (torn ?a)) (in ?a hand) (visible ?a) (visible hand))
    :effect (and (not (torn ?a)) (in ?a hand) (visible ?a) (visible hand)))

  ; 66 Pretending to close [something] without actually closing it
  (:action pretend-close
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (open ?a) (visible ?a) (visible hand))
    :effect (and (visible hand) (open ?a) (visible ?a)))

  ; 67 Pretending to open [something] without actually opening it
  (:action pretend-open
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (closed ?a) (visible ?a) (visible hand))
    :effect (and (visible hand) (closed ?a) (visible ?a)))

  ; 68 Pretending to pick [something] up
  (:action pretend-pick-up
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (visible hand) (onsurface ?a) (not (in ?a hand)) (visible ?a)))

  ; 69 Pretending to poke [something]
  (:action pretend-poke
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (not (touching ?a hand)) (visible ?a) (visible hand))
    :effect (and (not (touching ?a hand)) (not (touching hand ?a)) (visible ?a) (visible hand)))

  ; 70 Pretending to pour [something] out of [something], but [something] is empty
  ; (the third slot names the container again; nothing of the first is in either)
  (:action pretend-pour-out-of
    :parameters (?a - sth ?b - sth ?c - sth)
    :precondition (and (not (= ?a ?b)) (not (= ?a ?c)) (not (= ?b ?c))
      (in ?b hand) (empty ?b) (empty ?c) (not (in ?a ?b)) (not (in ?a ?c)) (visible ?b))
    :effect (and (in ?b hand) (empty ?b) (empty ?c) (not (in ?a ?b)) (not (in ?a ?c))
                 (visible ?b)))

  ; 71 Pretending to put [something] behind [something]
  (:action pretend-put-behind
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (behind ?a ?b)) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (visible hand) (in ?a hand) (not (behind ?a ?b)) (not (touching ?a ?b)) (visible ?a)
                 (visible ?b)))

  ; 72 Pretending to put [something] into [something]
  (:action pretend-put-into
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (in ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (visible hand) (in ?a hand) (not (in ?a ?b)) (visible ?a) (visible ?b)))

  ; 73 Pretending to put [something] next to [something]
  (:action pretend-put-nextto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (visible hand) (in ?a hand) (not (touching ?a ?b)) (visible ?a) (visible ?b)))

  ; 74 Pretending to put [something] on a surface
  (:action pretend-put-on-surface
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a))
    :effect (and (visible hand) (in ?a hand) (visible ?a)))

  ; 75 Pretending to put [something] onto [something]
  (:action pretend-put-onto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (on ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (visible hand) (in ?a hand) (not (on ?a ?b)) (visible ?a) (visible ?b)))

  ; 76 Pretending to put [something] underneath [something]
  (:action pretend-put-underneath
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (under ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (visible hand) (in ?a hand) (not (under ?a ?b)) (visible ?a) (visible ?b)))

  ; 77 Pretending to scoop [something] up with [something]
  (:action pretend-scoop-up-with
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?a)) (not (far ?b)) (not (= ?a ?b))
      (in ?b hand) (not (in ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (in ?b hand) (not (in ?a ?b)) (visible ?a) (visible ?b)))

  ; 78 Pretending to spread air onto [something]
  (:action pretend-spread-air-onto
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (not (touching ?a hand)) (visible ?a) (visible hand))
    :effect (and (visible hand) (not (touching ?a hand)) (not (touching hand ?a)) (visible ?a)))

  ; 79 Pretending to sprinkle air onto [something]
  (:action pretend-sprinkle-air-onto
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (not (touching ?a hand)) (visible ?a) (visible hand))
    :effect (and (visible hand) (not (touching ?a hand)) (not (touching hand ?a)) (visible ?a)))

  ; 80 Pretending to squeeze [something]
  (:action pretend-squeeze
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (deformed ?a)) (visible ?a) (visible hand))
    :effect (and (in ?a hand) (not (deformed ?a)) (visible ?a)))

  ; 81 Pretending to take [something] from [somewhere]
  (:action pretend-take-from
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (far ?a)) (not (= ?a ?b))
      (touching ?a ?b) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (visible hand) (touching ?a ?b) (not (in ?a hand)) (visible ?a)))

  ; 82 Pretending to take [something] out of [something]
  (:action pretend-take-out-of
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (far ?a)) (not (= ?a ?b))
      (in ?a ?b) (not (in ?a hand)) (visible ?b) (visible hand))
    :effect (and (visible hand) (in ?a ?b) (not (in ?a hand)) (visible ?b)))

  ; 83 Pretending to throw [something]
  (:action pretend-throw
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a) (visible hand))
    :effect (and (in ?a hand) (visible ?a) (visible hand)))

  ; 84 Pretending to turn [something] upside down
  (:action pretend-turn-upside-down
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (visible ?a) (visible hand))
    :effect (and (visible hand) (visible ?a)))

  ; 85 Pulling [something] from behind of [something]
  (:action pull-from-behind
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?b)) (not (far ?a)) (not (= ?a ?b)) (behind ?a ?b) (visible ?b)
                       (visible hand))
    :effect (and (not (behind ?a ?b)) (touching ?a hand) (touching hand ?a) (visible ?a)
                 (visible ?b)))

  ; 86 Pulling [something] from left to right
  (:action pull-left-to-right
    :parameters (?a - sth)
    :precondition (and (onsurface ?a) (is-holdable ?a) (not (is-fluid ?a)) (left ?a) (touching ?a hand) (visible ?a))
    :effect (and (right ?a) (not (left ?a)) (touching ?a hand) (touching hand ?a) (right hand)
                 (visible ?a)))

  ; 87 Pulling [something] from right to left
  (:action pull-right-to-left
    :parameters (?a - sth)
    :precondition (and (onsurface ?a) (is-holdable ?a) (not (is-fluid ?a)) (right ?a) (touching ?a hand) (visible ?a))
    :effect (and (left ?a) (not (right ?a)) (touching ?a hand) (touching hand ?a) (left hand)
                 (visible ?a)))

  ; 88 Pulling [something] onto [something]
  (:action pull-onto
    :parameters (?a - sth ?b - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (not (far ?b)) (not (= ?a ?b))
      (touching ?a hand) (not (on ?a ?b)) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    ; the post frames show the hand still on a: it may have let a rest on b or still
    ; grip it there (a held thing is on nothing), so only what is true either way holds
    :effect (and (above ?a ?b) (touching ?a ?b) (oneof (on ?a ?b) (in ?a hand))
                 (visible ?a) (visible ?b)))

  ; 89 Pulling [something] out of [something]
  (:action pull-out-of
    :parameters (?a - sth ?b - sth)
    ; before the grip, as taking and digging out: the hand grips a inside b as it starts
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (= ?a ?b)) (in ?a ?b) (visible ?b)
                       (visible hand))
    :effect (and (not (in ?a ?b)) (not (touching ?a ?b)) (in ?a hand) (visible ?a) (visible ?b)))

  ; 90 Pulling two ends of [something] but nothing happens
  (:action pull-ends-nothing
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (stretched ?a)) (not (broken ?a)) (not (torn ?a))
      (visible ?a) (visible hand))
    :effect (and (in ?a hand) (not (stretched ?a)) (not (broken ?a)) (not (torn ?a))
                 (visible ?a) (visible hand)))

  ; 91 Pulling two ends of [something] so that it gets stretched
  (:action pull-ends-stretch
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (stretched ?a)) (not (broken ?a)) (visible ?a)
                       (visible hand))
    :effect (and (stretched ?a) (in ?a hand) (visible ?a) (visible hand)))

  ; 92 Pulling two ends of [something] so that it separates into two pieces
  (:action pull-ends-separate
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (broken ?a)) (visible ?a) (visible hand))
    :effect (and (oneof (broken ?a) (not (broken ?a))) (in ?a hand) (visible ?a) (visible hand)))

  ; 93 Pushing [something] from left to right
  (:action push-left-to-right
    :parameters (?a - sth)
    :precondition (and (onsurface ?a) (touching ?a hand) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (left ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (visible hand) (oneof (touching ?a hand) (not (touching ?a hand))) (right ?a) (not (left ?a)) (visible ?a)))

  ; 94 Pushing [something] from right to left
  (:action push-right-to-left
    :parameters (?a - sth)
    :precondition (and (onsurface ?a) (touching ?a hand) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (right ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (visible hand) (oneof (touching ?a hand) (not (touching ?a hand))) (left ?a) (not (right ?a)) (visible ?a)))

  ; 95 Pushing [something] off of [something]
  (:action push-off-of
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (touching ?a hand) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?b)) (not (far ?a)) (not (= ?a ?b)) (on ?a ?b) (not (in ?a hand))
                       (visible ?a) (visible ?b))
    :effect (and (oneof (touching ?a hand) (not (touching ?a hand))) (not (on ?a ?b)) (not (above ?a ?b)) (not (touching ?a ?b))
                 (visible ?b)))

  ; 96 Pushing [something] onto [something]
  (:action push-onto
    :parameters (?a - sth ?b - sth)
    :precondition (and (onsurface ?a) (not (is-fluid ?b)) (touching ?a hand) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?b)) (not (far ?a)) (not (= ?a ?b))
      (not (on ?a ?b)) (not (in ?a hand)) (visible ?a) (visible ?b) (visible hand))
    :effect (and (visible hand) (not (onsurface ?a)) (oneof (touching ?a hand) (not (touching ?a hand))) (on ?a ?b) (visible ?a) (visible ?b)))

  ; 97 Pushing [something] so it spins
  (:action push-spin
    :parameters (?a - sth)
    :precondition (and (touching ?a hand) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (onsurface ?a) (not (touching ?a hand)) (not (touching hand ?a)) (visible ?a)))

  ; 98 Pushing [something] so that it almost falls off but doesn't
  (:action push-almost-fall-off
    :parameters (?a - sth)
    :precondition (and (touching ?a hand) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (visible hand) (oneof (touching ?a hand) (not (touching ?a hand))) (onsurface ?a) (visible ?a)))

  ; 99 Pushing [something] so that it falls off the table
  (:action push-fall-off-table
    :parameters (?a - sth)
    :precondition (and (touching ?a hand) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and
                 ; it lands on the floor or a table, which onsurface covers
                 (oneof (onsurface ?a) (not (onsurface ?a))) (not (touching ?a hand)) (not (touching hand ?a))))

  ; 100 Pushing [something] so that it slightly moves
  (:action push-slightly
    :parameters (?a - sth)
    :precondition (and (touching ?a hand) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (visible hand) (oneof (touching ?a hand) (not (touching ?a hand))) (onsurface ?a) (visible ?a)))

  ; 101 Pushing [something] with [something]
  (:action push-with
    :parameters (?a - sth ?b - sth)
    :precondition (and (is-holdable ?a) (not (touching ?a ?b)) (not (is-fluid ?a)) (not (far ?a)) (not (far ?b)) (not (= ?a ?b))
      (in ?b hand) (not (in ?a hand)) (onsurface ?a) (visible ?a) (visible ?b))
    :effect (and (in ?b hand) (oneof (touching ?a ?b) (not (touching ?a ?b))) (onsurface ?a) (visible ?a) (visible ?b)))

  ; 103 Putting [something] and [something] on the table
  (:action put-two-on-table
    :parameters (?a - sth ?b - sth)
    :precondition (and (is-holdable ?a) (is-holdable ?b) (not (= ?a ?b)) (visible hand))
    :effect (and (not (far ?a)) (not (far ?b)) (onsurface ?a) (onsurface ?b) (not (in ?a hand)) (not (in ?b hand))
                 (not (touching ?a hand)) (not (touching hand ?a)) (not (touching ?b hand))
                 (not (touching hand ?b)) (visible ?a) (visible ?b)))

  ; 104 Putting [something] behind [something]
  (:action put-behind
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (in ?b hand)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (behind ?a ?b)) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (far ?a)) (onsurface ?a) (behind ?a ?b) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?b)))

  ; 105 Putting [something] in front of [something]
  (:action put-infront
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (in ?b hand)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (infront ?a ?b)) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (far ?a)) (onsurface ?a) (infront ?a ?b) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))
                 (visible ?a) (visible ?b)))

  ; 106 Putting [something] into [something]
  (:action put-into
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (in ?a ?b)) (not (touching ?a ?b)) (fits ?a ?b) (not (closed ?b))
      (visible ?a) (visible ?b) (visible hand))
    :effect (and (not (attached ?a ?b)) (not (far ?a)) (in ?a ?b) (not (empty ?b)) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))
                 (visible ?b)))

  ; 107 Putting [something] next to [something]
  (:action put-nextto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (in ?b hand)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (nextto ?a ?b)) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (far ?a)) (onsurface ?a) (nextto ?a ?b) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))
                 (visible ?a) (visible ?b)))

  ; 108 Putting [something] on a flat surface without letting it roll
  (:action put-on-flat-surface
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a))
    :effect (and (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 109 Putting [something] on a surface
  (:action put-on-surface
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a))
    :effect (and (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 110 Putting [something] on the edge of [something] so it is not supported and falls down
  (:action put-on-edge-fall
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (on ?a ?b)) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    ; where a lands (the table, the floor) is not said
    :effect (and (not (far ?a)) (not (on ?a ?b)) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?b)))

  ; 111 Putting [something] onto a slanted surface but it doesn't glide down
  (:action put-onto-slanted-no-glide
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a))
    ; a stays on the slope, a propped book, board or tray: not on the table
    :effect (and (not (far ?a)) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 112 Putting [something] onto [something]
  (:action put-onto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (on ?a ?b)) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (attached ?a ?b)) (not (far ?a)) (on ?a ?b) (not (in ?a hand)) (not (touching ?a hand)) (not (touching hand ?a))
                 (visible ?a) (visible ?b)))

  ; 113 Putting [something] onto [something else that cannot support it] so it falls down
  (:action put-onto-fall
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (on ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (far ?a)) (oneof (touching ?a ?b) (not (touching ?a ?b))) (onsurface ?a) (not (on ?a ?b)) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?b)))

  ; 114 Putting [something similar to other things that are already on the table]
  (:action put-similar
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a))
    :effect (and (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 115 Putting [something] that can't roll onto a slanted surface, so it slides down
  (:action put-onto-slanted-slide
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a))
    :effect (and (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))))

  ; 116 Putting [something] that can't roll onto a slanted surface, so it stays where it is
  (:action put-onto-slanted-stay
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a))
    ; a stays on the slope, a propped book, board or tray: not on the table
    :effect (and (not (far ?a)) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 117 Putting [something that cannot actually stand upright] upright on the table, so it falls on its side
  (:action put-upright-fall
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a))
    :effect (and (not (far ?a)) (onsurface ?a) (not (upright ?a)) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))
                 (visible ?a)))

  ; 118 Putting [something] underneath [something]
  (:action put-underneath
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (under ?a ?b)) (visible ?a) (visible ?b))
    ; b often comes to rest on a (a coaster under a cup, paper under a book)
    :effect (and (not (far ?a)) (onsurface ?a) (under ?a ?b) (oneof (on ?b ?a) (not (on ?b ?a)))
                 (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?b)))

  ; 119 Putting [something] upright on the table
  (:action put-upright
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a))
    :effect (and (not (far ?a)) (onsurface ?a) (upright ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))
                 (visible ?a)))

  ; 120 Putting [something], [something] and [something] on the table
  (:action put-three-on-table
    :parameters (?a - sth ?b - sth ?c - sth)
    :precondition (and (is-holdable ?c) (is-holdable ?a) (is-holdable ?b) (not (= ?a ?b)) (not (= ?a ?c)) (not (= ?b ?c)) (visible hand))
    :effect (and (not (far ?a)) (not (far ?b)) (not (far ?c)) (onsurface ?a) (onsurface ?b) (onsurface ?c)
                 (not (in ?a hand)) (not (in ?b hand)) (not (in ?c hand))
                 (visible ?a) (visible ?b) (visible ?c)))

  ; 121 Removing [something], revealing [something] behind
  (:action remove-revealing
    :parameters (?a - sth ?b - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (far ?a)) (not (= ?a ?b)) (infront ?a ?b)
                       (visible ?a) (visible hand))
    :effect (and (visible hand) (not (infront ?a ?b)) (visible ?b)))

  ; 122 Rolling [something] on a flat surface
  (:action roll-on-flat-surface
    :parameters (?a - sth)
    :precondition (and (touching ?a hand) (is-holdable ?a) (not (is-fluid ?a)) (not (far ?a)) (onsurface ?a) (visible ?a) (visible hand))
    :effect (and (visible hand) (oneof (touching ?a hand) (not (touching ?a hand))) (onsurface ?a) (visible ?a)))

  ; 123 Scooping [something] up with [something]
  (:action scoop-up-with
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (touching ?a ?b)) (not (far ?a)) (not (far ?b)) (not (= ?a ?b)) (in ?b hand) (not (in ?a ?b))
                       (visible ?a) (visible ?b))
    :effect (and (in ?a ?b) (not (empty ?b)) (in ?b hand) (visible ?b)))

  ; 124 Showing a photo of [something] to the camera
  (:action show-photo
    :parameters (?a - sth)
    :precondition (and (visible ?a) (visible hand))
    :effect (and (visible ?a) (visible hand)))

  ; 125 Showing [something] behind [something]
  (:action show-behind
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (not (is-fluid ?b)) (not (= ?a ?b)) (behind ?a ?b) (visible ?a) (visible ?b))
    :effect (and (behind ?a ?b) (visible ?a) (visible ?b)))

  ; 126 Showing [something] next to [something]
  (:action show-nextto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (not (is-fluid ?b)) (not (= ?a ?b)) (nextto ?a ?b) (visible ?a) (visible ?b))
    :effect (and (nextto ?a ?b) (visible ?a) (visible ?b)))

  ; 127 Showing [something] on top of [something]
  (:action show-on-top-of
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (not (is-fluid ?b)) (not (= ?a ?b)) (on ?a ?b) (visible ?a) (visible ?b))
    :effect (and (on ?a ?b) (visible ?a) (visible ?b)))

  ; 128 Showing [something] to the camera
  (:action show-to-camera
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (visible ?a))
    :effect (and (visible ?a)))

  ; 129 Showing that [something] is empty
  (:action show-empty
    :parameters (?a - sth)
    ; a box or a jar is often opened first: open only when it is shown (the effect)
    :precondition (and (not (far ?a)) (empty ?a) (visible ?a))
    :effect (and (empty ?a) (not (closed ?a)) (visible ?a)))

  ; 130 Showing that [something] is inside [something]
  (:action show-inside
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (not (is-fluid ?b)) (not (= ?a ?b)) (in ?a ?b) (visible ?a) (visible ?b))
    :effect (and (in ?a ?b) (visible ?a) (visible ?b)))

  ; 131 [Something] being deflected from [something]
  (:action deflect-from
    :parameters (?a - sth ?b - sth)
    ; b is often a wall, a door, the floor or furniture: its size is not stated
    :precondition (and (is-holdable ?a) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (= ?a ?b)) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (touching ?a ?b)) (visible ?b)))

  ; 132 [Something] colliding with [something] and both are being deflected
  (:action collide-deflect
    :parameters (?a - sth ?b - sth)
    :precondition (and (is-holdable ?a) (is-holdable ?b) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (= ?a ?b)) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (touching ?a ?b))))

  ; 133 [Something] colliding with [something] and both come to a halt
  (:action collide-halt
    :parameters (?a - sth ?b - sth)
    :precondition (and (is-holdable ?a) (is-holdable ?b) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (= ?a ?b)) (not (touching ?a ?b)) (visible ?a) (visible ?b))
    :effect (and (not (attached ?a ?b)) (not (in ?a ?b)) (not (in ?b ?a)) (not (on ?a ?b)) (not (on ?b ?a)) (oneof (touching ?a ?b) (not (touching ?a ?b))) (visible ?a) (visible ?b)))

  ; 134 [Something] falling like a feather or paper
  (:action fall-like-feather
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (not (is-rigid ?a)) (not (onsurface ?a)) (visible ?a))
    :effect (and (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 135 [Something] falling like a rock
  (:action fall-like-rock
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (not (is-fluid ?a)) (not (onsurface ?a)) (visible ?a))
    :effect (and (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))))

  ; 136 Spilling [something] behind [something]
  (:action spill-behind
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?a)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b)) (is-fluid ?a)
                       (visible ?b))
    :effect (and (oneof (touching ?a ?b) (not (touching ?a ?b))) (behind ?a ?b) (visible ?b)))

  ; 137 Spilling [something] next to [something]
  (:action spill-nextto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?a)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b)) (is-fluid ?a)
                       (visible ?b))
    :effect (and (oneof (touching ?a ?b) (not (touching ?a ?b))) (nextto ?a ?b) (visible ?a) (visible ?b)))

  ; 138 Spilling [something] onto [something]
  (:action spill-onto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?a)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b)) (is-fluid ?a) (not (on ?a ?b)) (visible ?b))
    :effect (and (on ?a ?b) (visible ?a) (visible ?b)))

  ; 139 Spinning [something] so it continues spinning
  (:action spin-continue
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (onsurface ?a) (touching ?a hand) (visible ?a))
    :effect (and (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 140 Spinning [something] that quickly stops spinning
  (:action spin-stop
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (onsurface ?a) (touching ?a hand) (visible ?a))
    :effect (and (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 141 Spreading [something] onto [something]
  (:action spread-onto
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?a)) (not (far ?b)) (not (= ?a ?b)) (visible ?b) (visible hand))
    :effect (and (visible hand) (on ?a ?b) (visible ?a) (visible ?b)))

  ; 142 Sprinkling [something] onto [something]
  (:action sprinkle-onto
    :parameters (?a - sth ?b - sth)
    ; sprinkled: salt, sugar, spices, glitter, water: no shape of its own, not a fluid mostly
    :precondition (and (not (is-fluid ?b)) (not (far ?a)) (not (far ?b)) (not (= ?a ?b))
      (not (is-rigid ?a)) (not (is-holdable ?a)) (not (is-bendable ?a)) (not (is-tearable ?a)) (not (open ?a)) (not (closed ?a))
      (not (upright ?a)) (not (stacked ?a)) (not (empty ?a)) (not (broken ?a)) (not (twisted ?a))
      (not (stretched ?a)) (not (deformed ?a)) (not (attached ?a ?b))
      (visible ?b) (visible hand))
    :effect (and (visible hand) (on ?a ?b) (visible ?b)))

  ; 143 Squeezing [something]
  (:action squeeze
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (is-rigid ?a)) (visible hand))
    :effect (and (oneof (deformed ?a) (not (deformed ?a))) (in ?a hand) (visible hand)))

  ; 145 Stuffing [something] into [something]
  (:action stuff-into
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (in ?a ?b)) (not (is-rigid ?a)) (not (closed ?b)) (visible ?a) (visible ?b))
    :effect (and (visible hand) (in ?a ?b) (not (empty ?b)) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))
                 (visible ?b)))

  ; 146 Taking [one of many similar things on the table]
  (:action take-one-of-many
    :parameters (?a - sth)
    :precondition (and (not (far ?a)) (onsurface ?a) (not (in ?a hand)) (visible ?a) (visible hand))
    :effect (and (in ?a hand) (not (onsurface ?a))))

  ; 147 Taking [something] from [somewhere]
  (:action take-from
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (far ?a)) (not (= ?a ?b)) (touching ?a ?b)
                       (not (in ?a hand)) (visible ?a) (visible hand))
    ; right after taking, a is often held up over b
    :effect (and (in ?a hand) (not (touching ?a ?b)) (not (on ?a ?b)) (not (in ?a ?b))
                 (not (attached ?a ?b))))

  ; 148 Taking [something] out of [something]
  (:action take-out-of
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (far ?a)) (not (= ?a ?b)) (in ?a ?b) (not (in ?a hand))
                       (visible ?b) (visible hand))
    :effect (and (not (in ?a ?b)) (not (touching ?a ?b)) (in ?a hand) (visible ?a) (visible ?b)))

  ; 149 Tearing [something] into two pieces
  (:action tear-into-two
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (torn ?a)) (visible ?a) (visible hand))
    :effect (and (torn ?a) (in ?a hand) (visible ?a) (visible hand)))

  ; 150 Tearing [something] just a little bit
  (:action tear-a-little
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (torn ?a)) (visible ?a) (visible hand))
    :effect (and (torn ?a) (in ?a hand) (visible ?a) (visible hand)))

  ; 151 Throwing [something]
  (:action throw
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a) (visible hand))
    :effect (and (not (in ?a hand)) (not (touching ?a hand)) (not (touching hand ?a))))

  ; 152 Throwing [something] against [something]
  (:action throw-against
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (= ?a ?b)) (in ?a hand) (not (touching ?a ?b)) (visible ?a)
                       (visible ?b))
    :effect (and (not (in ?a hand)) (not (touching ?a hand)) (not (touching hand ?a)) (visible ?b)))

  ; 153 Throwing [something] in the air and catching it
  (:action throw-catch
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a) (visible hand))
    :effect (and (in ?a hand) (visible ?a) (visible hand)))

  ; 154 Throwing [something] in the air and letting it fall
  (:action throw-let-fall
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (visible ?a) (visible hand))
    :effect (and (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a))))

  ; 155 Throwing [something] onto a surface
  (:action throw-onto-surface
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (onsurface ?a)) (visible ?a))
    :effect (and (onsurface ?a) (not (in ?a hand)) (not (touching ?a hand))
                 (not (touching hand ?a)) (visible ?a)))

  ; 156 Tilting [something] with [something] on it slightly so it doesn't fall down
  (:action tilt-no-fall
    :parameters (?a - sth ?b - sth)
    :precondition (and (in ?a hand) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (= ?a ?b)) (on ?b ?a) (touching ?a hand) (visible ?a) (visible ?b))
    :effect (and (on ?b ?a) (touching ?a hand) (touching hand ?a) (oneof (upright ?a) (not (upright ?a))) (visible ?a)
                 (visible ?b)))

  ; 157 Tilting [something] with [something] on it until it falls off
  (:action tilt-fall-off
    :parameters (?a - sth ?b - sth)
    :precondition (and (in ?a hand) (not (is-fluid ?b)) (not (is-fluid ?a)) (not (= ?a ?b)) (on ?b ?a) (touching ?a hand) (visible ?a) (visible ?b))
    ; not (upright a) is left out: after b falls off, the hand lowers a back, and the post
    ; frames (a still moving with the hand) show that, not the tilt
    :effect (and (onsurface ?b) (not (on ?b ?a)) (not (above ?b ?a)) (not (touching ?b ?a))
                 (touching ?a hand) (touching hand ?a) (visible ?a)))

  ; 158 Tipping [something] over
  (:action tip-over
    :parameters (?a - sth)
    :precondition (and (touching ?a hand) (is-holdable ?a) (not (far ?a)) (upright ?a) (visible ?a) (visible hand))
    :effect (and (visible hand) (oneof (touching ?a hand) (not (touching ?a hand))) (not (upright ?a)) (visible ?a)))

  ; 159 Tipping [something] with [something in it] over, so [something in it] falls out
  ; (the second and third slot usually name the same contents: both fall out)
  (:action tip-over-falls-out
    :parameters (?a - sth ?b - sth ?c - sth)
    :precondition (and (is-holdable ?a) (not (= ?a ?b)) (not (= ?a ?c)) (not (= ?b ?c))
      (upright ?a) (in ?b ?a) (in ?c ?a) (visible ?a) (visible hand))
    :effect (and (onsurface ?b) (onsurface ?c) (not (upright ?a)) (not (in ?b ?a)) (not (in ?c ?a)) (visible ?a)))

  ; 160 Touching (without moving) [part] of [something]
  (:action touch-part-of
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?b)) (not (far ?a)) (not (= ?a ?b)) (attached ?a ?b) (visible ?b)
                       (visible hand))
    :effect (and (touching ?a hand) (touching hand ?a) (attached ?a ?b) (visible ?b)
                 (visible hand)))

  ; 161 Trying but failing to attach [something] to [something] because it doesn't stick
  (:action fail-attach-to
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b))
      (in ?a hand) (not (attached ?a ?b)) (visible ?a) (visible ?b) (visible hand))
    ; to show that it does not stick people often let go: a may fall out of view
    :effect (and (not (far ?a)) (not (attached ?a ?b)) (oneof (touching ?a ?b) (not (touching ?a ?b))) (oneof (in ?a hand) (not (in ?a hand))) (visible ?b)))

  ; 162 Trying to bend [something unbendable] so nothing happens
  (:action fail-bend
    :parameters (?a - sth)
    :precondition (and (not (is-bendable ?a)) (in ?a hand) (not (deformed ?a)) (not (broken ?a))
      (visible ?a) (visible hand))
    :effect (and (in ?a hand) (not (deformed ?a)) (not (broken ?a)) (visible ?a) (visible hand)))

  ; 163 Trying to pour [something] into [something], but missing so it spills next to it
  (:action pour-into-miss
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (far ?a)) (not (is-fluid ?b)) (not (touching ?a ?b)) (not (far ?b)) (not (= ?a ?b)) (is-fluid ?a) (visible ?b) (visible hand))
    :effect (and (oneof (touching ?a ?b) (not (touching ?a ?b))) (visible hand) (nextto ?a ?b) (visible ?a) (visible ?b)))

  ; 164 Turning [something] upside down
  (:action turn-upside-down
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (touching ?a hand) (not (far ?a)) (visible ?a) (visible hand))
    :effect (and (visible hand) (not (upright ?a)) (visible ?a)))

  ; 165 Turning the camera downwards while filming [something]
  ; (the camera tilts down: what it films moves up in the frame)
  (:action turn-camera-down
    :parameters (?a - sth)
    :precondition (and (visible ?a) (not (high ?a)) (not (touching ?a hand))
      ; the hand turns the camera: none in view (boxes check it: a frame with one is not picked)
      (not (visible hand)))
    :effect (and (not (low ?a)) (visible ?a) (not (visible hand))
                 ; the turn moves a toward the high side of the frame: it may get there
                 (oneof (high ?a) (not (high ?a)))))

  ; 166 Turning the camera left while filming [something]
  (:action turn-camera-left
    :parameters (?a - sth)
    :precondition (and (visible ?a) (not (right ?a)) (not (touching ?a hand))
      ; the hand turns the camera: none in view (boxes check it: a frame with one is not picked)
      (not (visible hand)))
    :effect (and (not (left ?a)) (visible ?a) (not (visible hand))
                 ; the turn moves a toward the right side of the frame: it may get there
                 (oneof (right ?a) (not (right ?a)))))

  ; 167 Turning the camera right while filming [something]
  (:action turn-camera-right
    :parameters (?a - sth)
    :precondition (and (visible ?a) (not (left ?a)) (not (touching ?a hand))
      ; the hand turns the camera: none in view (boxes check it: a frame with one is not picked)
      (not (visible hand)))
    :effect (and (not (right ?a)) (visible ?a) (not (visible hand))
                 ; the turn moves a toward the left side of the frame: it may get there
                 (oneof (left ?a) (not (left ?a)))))

  ; 168 Turning the camera upwards while filming [something]
  (:action turn-camera-up
    :parameters (?a - sth)
    :precondition (and (visible ?a) (not (low ?a)) (not (touching ?a hand))
      ; the hand turns the camera: none in view (boxes check it: a frame with one is not picked)
      (not (visible hand)))
    :effect (and (not (high ?a)) (visible ?a) (not (visible hand))
                 ; the turn moves a toward the low side of the frame: it may get there
                 (oneof (low ?a) (not (low ?a)))))

  ; 169 Twisting (wringing) [something] wet until water comes out
  (:action wring
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (not (is-rigid ?a)) (not (twisted ?a)) (visible ?a)
                       (visible hand))
    :effect (and (twisted ?a) (in ?a hand) (visible ?a) (visible hand)))

  ; 170 Twisting [something]
  (:action twist
    :parameters (?a - sth)
    :precondition (and (in ?a hand) (touching ?a hand) (not (twisted ?a)) (visible ?a) (visible hand))
    ; caps, lids and knobs turn without taking a twisted shape; cloth and wire do
    :effect (and (oneof (twisted ?a) (not (twisted ?a))) (visible ?a)))

  ; 171 Uncovering [something]
  (:action uncover
    :parameters (?a - sth)
    ; a lid lifted off a pot or a partial cover leaves a in view before
    :precondition (and (not (in ?a hand)) (not (is-fluid ?a)) (not (far ?a)) (visible hand))
    :effect (and (visible ?a)))

  ; 172 Unfolding [something]
  (:action unfold
    :parameters (?a - sth)
    :precondition (and (is-holdable ?a) (touching ?a hand) (not (far ?a)) (folded ?a) (visible ?a) (visible hand))
    :effect (and (visible hand) (not (folded ?a)) (visible ?a)))

  ; 173 Wiping [something] off of [something]
  (:action wipe-off
    :parameters (?a - sth ?b - sth)
    :precondition (and (not (is-fluid ?b)) (not (far ?b)) (not (far ?a)) (not (= ?a ?b)) (on ?a ?b) (visible ?a)
                       (visible ?b) (visible hand))
    :effect (and (visible hand) (not (on ?a ?b)) (not (above ?a ?b)) (not (touching ?a ?b)) (visible ?b)))
)
