# Real-time iteration on a cvxpy problem built once with parameters (DPP): hoverform/solvers/rti.py
name: rti_cvxpy
max_iter: 200
tol: 1.0e-06
max_failures: 3
time_cap: null
label: ""            # results name (empty: name)
options:
  qp: cvxpy         # the QP back end (hoverform/solvers/qp.py)
  cvxpy: CLARABEL   # any cvxpy QP solver installed (cvxpy.installed_solvers()); OSQP stalls on these QPs
  codegen: true
  init_iter: 30
