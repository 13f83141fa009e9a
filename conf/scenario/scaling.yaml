# Beyond the thesis: the nominal case for any formation; pick it with
# formation=line|wedge|grid|column formation.size=N.
defaults:
  - /schema/scenario@_here_
  - _self_

name: scaling
fit_formation: true
