# fatrop through casadi.nlpsol, as a general NLP solver (no stage structure in
# the pseudospectral OCP): hoverform/solvers/fatrop.py
defaults:
  - /schema/solver@_here_
  - _self_

name: fatrop
options:
  fatrop: {}    # raw fatrop options
