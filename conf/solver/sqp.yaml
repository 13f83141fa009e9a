# CasADi sqpmethod (Gauss-Newton Hessian) with a sparse QP back end: hoverform/solvers/sqp.py
defaults:
  - /schema/solver@_here_
  - _self_

name: sqp
options:
  qpsol: qrqp          # qrqp, osqp, proxqp, qpoases, daqp, highs (where installed)
  hessian: gauss-newton   # or exact (indefinite here: regularised)
  qpsol_options: {}
