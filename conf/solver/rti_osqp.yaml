# Real-time iteration on OSQP directly (set up once, values updated): hoverform/solvers/rti.py
defaults:
  - /schema/solver@_here_
  - _self_

name: rti_osqp
options:
  qp: osqp          # the QP back end (hoverform/solvers/qp.py)
  codegen: true
  init_iter: 30
  osqp: {eps_abs: 1.0e-04, eps_rel: 1.0e-04, polish: true, max_iter: 20000}   # ADMM needs many iterations here
