; The lab domain: the robot language L of Puja et al. (Table I) as typed STRIPS.
; Relations are binary (Clear and Empty are unary); which predicates the visual
; stream checks and which are bookkeeping is said in language.yaml beside this file.
; Plain STRIPS + typing on purpose: Fast Downward and pyperplan both accept it.
(define (domain lab)
  (:requirements :strips :typing)
  (:types
    item effector landmark - object
    location fixture agent - landmark
    surface container - location
    mobile human - agent)

  (:constants
    robot - mobile
    person - human
    robothand hand - effector
    floor - surface)

  (:predicates
    (closeto ?a - object ?b - object)      ; a is within reach of b
    (found ?r - mobile ?x - object)         ; x is in the robot's view
    (free ?a - agent ?h - effector)            ; the agent's hand holds nothing
    (holding ?a - agent ?x - item)
    (inside ?x - item ?c - container)
    (on ?x - item ?s - surface)
    (infront ?r - mobile ?l - landmark)     ; the robot faces l
    (left ?x - object ?y - object)
    (right ?x - object ?y - object)
    (under ?x - object ?y - object)
    (behind ?x - object ?y - object)
    (clear ?l - landmark)                  ; a container's lid is open; a doorway is open
    (empty ?c - container)
    (hashand ?a - agent ?h - effector)         ; bookkeeping: whose hand is whose
    (armstowed ?r - mobile))                ; bookkeeping: the arm is folded for driving

  ;; ---- egocentric actions: they change the robot, not the world ----
  (:action approach
    :parameters (?r - mobile ?from - landmark ?to - landmark)
    :precondition (and (closeto ?r ?from) (armstowed ?r))
    :effect (and (closeto ?r ?to) (infront ?r ?to) (not (closeto ?r ?from)) (not (infront ?r ?from))))

  ;; approach ends facing the landmark; turn faces it again after a search moved the head or base
  (:action turn
    :parameters (?r - mobile ?l - landmark)
    :precondition (closeto ?r ?l)
    :effect (infront ?r ?l))

  (:action look-down
    :parameters (?r - mobile ?x - item ?s - surface)
    :precondition (and (infront ?r ?s) (on ?x ?s))
    :effect (found ?r ?x))

  (:action look-in
    :parameters (?r - mobile ?x - item ?c - container)
    :precondition (and (infront ?r ?c) (clear ?c) (inside ?x ?c))
    :effect (found ?r ?x))

  (:action localize
    :parameters (?r - mobile ?p - human)
    :precondition (closeto ?r ?p)
    :effect (and (found ?r ?p) (infront ?r ?p)))

  (:action raise-arm
    :parameters (?r - mobile ?h - effector ?p - human ?ph - effector)
    :precondition (and (found ?r ?p) (closeto ?r ?p) (hashand ?r ?h) (hashand ?p ?ph) (armstowed ?r))
    :effect (and (closeto ?h ?ph) (not (armstowed ?r))))

  (:action lower-arm
    :parameters (?r - mobile ?h - effector ?p - human ?ph - effector)
    :precondition (and (hashand ?r ?h) (hashand ?p ?ph))
    :effect (and (armstowed ?r) (not (closeto ?h ?ph))))

  ;; ---- supply actions: they change the world, and they can fail ----
  ;; grasp and lift end with the arm stowed, its hand away from the person's (a re-grasp from the floor after a
  ;; hand-over slipped must raise the arm to the person's hand again)
  (:action grasp
    :parameters (?r - mobile ?h - effector ?x - item ?s - surface)
    :precondition (and (hashand ?r ?h) (free ?r ?h) (closeto ?r ?s) (infront ?r ?s) (found ?r ?x) (on ?x ?s))
    :effect (and (holding ?r ?x) (not (free ?r ?h)) (not (on ?x ?s)) (armstowed ?r) (not (closeto ?h hand))))

  (:action lift
    :parameters (?r - mobile ?h - effector ?x - item ?c - container)
    :precondition (and (hashand ?r ?h) (free ?r ?h) (closeto ?r ?c) (clear ?c) (found ?r ?x) (inside ?x ?c))
    :effect (and (holding ?r ?x) (not (free ?r ?h)) (not (inside ?x ?c)) (armstowed ?r) (not (closeto ?h hand))))

  (:action place
    :parameters (?r - mobile ?h - effector ?x - item ?s - surface)
    :precondition (and (hashand ?r ?h) (holding ?r ?x) (closeto ?r ?s) (infront ?r ?s))
    :effect (and (on ?x ?s) (free ?r ?h) (not (holding ?r ?x))))

  (:action dispose
    :parameters (?r - mobile ?h - effector ?x - item ?c - container)
    :precondition (and (hashand ?r ?h) (holding ?r ?x) (closeto ?r ?c) (infront ?r ?c) (clear ?c))
    :effect (and (inside ?x ?c) (free ?r ?h) (not (holding ?r ?x)) (not (empty ?c))))

  (:action hand-over
    :parameters (?r - mobile ?h - effector ?x - item ?p - human ?ph - effector)
    :precondition (and (hashand ?r ?h) (hashand ?p ?ph) (holding ?r ?x) (closeto ?h ?ph) (free ?p ?ph))
    :effect (and (holding ?p ?x) (free ?r ?h) (not (holding ?r ?x)) (not (free ?p ?ph))))

  (:action open
    :parameters (?r - mobile ?h - effector ?c - container)
    :precondition (and (hashand ?r ?h) (free ?r ?h) (closeto ?r ?c) (infront ?r ?c))
    :effect (clear ?c))

  (:action close
    :parameters (?r - mobile ?h - effector ?c - container)
    :precondition (and (hashand ?r ?h) (free ?r ?h) (closeto ?r ?c) (infront ?r ?c) (clear ?c))
    :effect (not (clear ?c)))

  (:action push
    :parameters (?r - mobile ?h - effector ?d - fixture)
    :precondition (and (hashand ?r ?h) (free ?r ?h) (closeto ?r ?d) (infront ?r ?d))
    :effect (clear ?d)))
