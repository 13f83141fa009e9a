# Real-time iteration on a CasADi QP solver (conic), mapped over the craft:
# hoverform/solvers/rti.py (RtiConic; back end: hoverform/solvers/qp.py)
defaults:
  - /schema/solver@_here_
  - _self_

name: rti
options:
  qp: conic         # the QP back end (hoverform/solvers/qp.py): a CasADi conic plug-in per craft, mapped
  conic: daqp       # daqp, qrqp, proxqp, osqp, qpoases, highs (CasADi plug-ins that load here)
  qp_options: {}
  codegen: true
  threads: 1        # >1: the per-craft QPs on a CasADi thread map
  init_iter: 30
