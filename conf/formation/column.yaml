# hoverform.formation generator 'column'; formation.size=N members, spacing in m.
defaults:
  - schema
  - _self_

kind: column
