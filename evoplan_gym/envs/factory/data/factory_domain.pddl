; The Factory-v0 mission domain: a robot moves along roadmap edges, picks boxes at stations and
; drops them at drop stations. The failure facts the execution loop adds (route-blocked,
; no-safe-approach) forbid an edge or a station until they expire.
(define (domain factory)
  (:requirements :strips :typing :negative-preconditions)
  (:types robot waypoint station box)
  (:predicates
    (at ?r - robot ?w - waypoint)
    (edge ?from - waypoint ?to - waypoint)
    (attached ?s - station ?w - waypoint)
    (drop-station ?s - station)
    (box-at ?b - box ?s - station)
    (holding ?r - robot ?b - box)
    (hand-empty ?r - robot)
    (delivered ?b - box)
    (route-blocked ?from - waypoint ?to - waypoint)
    (no-safe-approach ?r - robot ?s - station))
  (:action move
    :parameters (?r - robot ?from - waypoint ?to - waypoint)
    :precondition (and (at ?r ?from) (edge ?from ?to) (not (route-blocked ?from ?to)))
    :effect (and (not (at ?r ?from)) (at ?r ?to)))
  (:action pick
    :parameters (?r - robot ?b - box ?s - station ?w - waypoint)
    :precondition (and (at ?r ?w) (attached ?s ?w) (box-at ?b ?s) (hand-empty ?r)
                       (not (no-safe-approach ?r ?s)))
    :effect (and (not (box-at ?b ?s)) (not (hand-empty ?r)) (holding ?r ?b)))
  (:action drop
    :parameters (?r - robot ?b - box ?s - station ?w - waypoint)
    :precondition (and (at ?r ?w) (attached ?s ?w) (drop-station ?s) (holding ?r ?b)
                       (not (no-safe-approach ?r ?s)))
    :effect (and (not (holding ?r ?b)) (hand-empty ?r) (delivered ?b))))
