# IPOPT (interior point, MUMPS) through casadi.nlpsol: hoverform/solvers/ipopt.py
defaults:
  - /schema/solver@_here_
  - _self_

name: ipopt
options:
  ipopt: {}   # raw IPOPT options, e.g. +solver.options.ipopt.linear_solver=mumps
