# Real-time iteration on OSQP directly (set up once, values updated): hoverform/solvers/rti.py
name: rti_osqp
max_iter: 200
tol: 1.0e-06
max_failures: 3
time_cap: null
label: ""            # results name (empty: name)
options:
  qp: osqp          # the QP back end (hoverform/solvers/qp.py)
  codegen: true
  init_iter: 30
  osqp: {eps_abs: 1.0e-04, eps_rel: 1.0e-04, polish: true, max_iter: 20000}   # ADMM needs many iterations here
