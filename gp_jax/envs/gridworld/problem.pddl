; Gridworld layout: the door joins room_a and room_b, the chest stands in room_b,
; each key matches one lock. The static propositions of every sampled state
; (in(chest, .), in(door, .), connects, matches) are read from :init.
(define (problem get-trophy)
  (:domain gridworld)
  (:objects
    room_a room_b - location
    door - portal
    chest - container
    trophy door_key chest_key - movable)
  (:init
    (in agent room_a)
    (in door room_a)
    (in door room_b)
    (in chest room_b)
    (in trophy chest)
    (in door_key room_a)
    (in chest_key room_a)
    (closed door)
    (locked door)
    (closed chest)
    (locked chest)
    (connects door room_a room_b)
    (connects door room_b room_a)
    (matches door_key door)
    (matches chest_key chest))
  (:goal (in trophy hand)))
