# Real-time iteration through qpsolvers, any installed back end: hoverform/solvers/rti.py
name: rti_qpsolvers
max_iter: 200
tol: 1.0e-06
max_failures: 3
time_cap: null
label: ""            # results name (empty: name)
options:
  qp: qpsolvers     # the QP back end (hoverform/solvers/qp.py)
  qpsolvers: clarabel  # clarabel, highs, osqp, scs, daqp, proxqp (qpsolvers.available_solvers); osqp is inexact here
  qp_options: {}
  codegen: true
  init_iter: 30
