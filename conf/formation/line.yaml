# hoverform.formation generator 'line'; formation.size=N members, spacing in m.
defaults:
  - schema
  - _self_

kind: line
