# Real-time iteration on a cvxpy problem built once with parameters (DPP): hoverform/solvers/rti.py
defaults:
  - /schema/solver@_here_
  - _self_

name: rti_cvxpy
options:
  qp: cvxpy         # the QP back end (hoverform/solvers/qp.py)
  cvxpy: CLARABEL   # any cvxpy QP solver installed (cvxpy.installed_solvers()); OSQP stalls on these QPs
  codegen: true
  init_iter: 30
