# Real-time iteration, one DAQP QP per craft per step, compiled linearisation:
# hoverform/solvers/rti.py (the fastest plug-in here)
defaults:
  - /schema/solver@_here_
  - _self_

name: rti_daqp
options:
  qp: daqp          # the QP back end (hoverform/solvers/qp.py): daqp, conic, osqp, qpsolvers, cvxpy
  codegen: true     # compile the linearisation, model cost and equality step to C (cached); else the VM
  init_iter: 30     # QPs of the first (untimed) plan, from the cold guess
  daqp: {}          # DAQP settings, e.g. primal_tol
