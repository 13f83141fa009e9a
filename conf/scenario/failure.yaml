# Thesis 4-2-3: V2 stops dead at 5.55 m and can no longer actuate.
defaults:
  - /schema/scenario@_here_
  - _self_

name: failure
failures:
  - {craft: 2, at_s: 5.55}
