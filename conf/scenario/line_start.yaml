# Thesis 4-2-2: all craft abreast at s = 0.6196 m (V1 at d = 0, V2 at +0.3, V3 at -0.3).
defaults:
  - /schema/scenario@_here_
  - _self_

name: line_start
initial: line
