; Generated lab scene: bring-screwdriver-table. The robot starts by the door, hand free, arm stowed.
(define (problem bring-screwdriver-table)
  (:domain lab)
  (:objects
    bottle cup hammer spraybottle screwdriver spanner - item
    table shelf chair - surface
    toolbox - container
    door tvmonitor - fixture)
  (:init
    (closeto robot door)
    (armstowed robot)
    (hashand robot robothand) (hashand person hand)
    (free robot robothand) (free person hand)
    (empty toolbox)
    (on bottle shelf)
    (on cup table)
    (on hammer shelf)
    (on spraybottle table)
    (on screwdriver table)
    (on spanner table)
    (left table shelf) (right shelf table)
    (behind tvmonitor table) (left toolbox table) (right table toolbox)
    (under chair table))
  (:goal (and (holding person screwdriver) (free robot robothand))))
