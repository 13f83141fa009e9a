# hoverform.formation generator 'column'; formation.size=N members, spacing in m.
defaults:
  - /schema/formation@_here_
  - _self_

kind: column
