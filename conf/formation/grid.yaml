# hoverform.formation generator 'grid'; formation.size=N members, spacing in m.
defaults:
  - /schema/formation@_here_
  - _self_

kind: grid
size: 9
