# Real-time iteration through qpsolvers, any installed back end: hoverform/solvers/rti.py
defaults:
  - /schema/solver@_here_
  - _self_

name: rti_qpsolvers
options:
  qp: qpsolvers     # the QP back end (hoverform/solvers/qp.py)
  qpsolvers: clarabel  # clarabel, highs, osqp, scs, daqp, proxqp (qpsolvers.available_solvers); osqp is inexact here
  qp_options: {}
  codegen: true
  init_iter: 30
