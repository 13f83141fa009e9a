# hoverform.formation generator 'line'; formation.size=N members, spacing in m.
defaults:
  - /schema/formation@_here_
  - _self_

kind: line
