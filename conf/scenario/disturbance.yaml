# Thesis 4-2-1: impulses on the plant at V_c path lengths (erratum 9: V1 at 4.3 m).
# direction is relative to the craft's path heading: back opposes the motion,
# forward pushes along it, left/right push towards that side (from the right = left).
# magnitude in N s (hoverform.scenarios.IMPULSE = 1.0: 0.19 m/s on the MVWT craft).
defaults:
  - /schema/scenario@_here_
  - _self_

name: disturbance
impulses:
  - {craft: 1, at_s: 4.3, direction: back, magnitude: 1.0}
  - {craft: 1, at_s: 8.2, direction: left, magnitude: 1.0}
  - {craft: 2, at_s: 2.05, direction: right, magnitude: 1.0}
  - {craft: 3, at_s: 6.3, direction: forward, magnitude: 1.0}
