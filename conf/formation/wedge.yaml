# hoverform.formation generator 'wedge'; formation.size=N members, spacing in m.
defaults:
  - /schema/formation@_here_
  - _self_

kind: wedge
size: 5
