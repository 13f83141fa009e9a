# The thesis formation: equilateral triangle of 3 members, 0.6 m sides, around V_c.
defaults:
  - /schema/formation@_here_
  - _self_

