# Thesis reference path (spec 9): Dubins (0, 0, 0) -> (0, 7, pi), R = 2 m, LSL;
# start in formation at the documented minimum speed, run to the end.
defaults:
  - /schema/scenario@_here_
  - _self_

name: nominal
