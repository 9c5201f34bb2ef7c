; The objects of one 20BN video: a, b, c are the template's slots in order
; (Something-Else boxes 0000, 0001, 0002); the hand is the domain's constant.
; Labels come from the actions alone: the initial state is empty and the goal
; is a placeholder.
(define (problem twentybn-video)
  (:domain twentybn)
  (:objects a b c - sth)
  (:init)
  (:goal (and)))
