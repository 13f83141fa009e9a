# Fault injection, the harness's chaos tool: wraps another plug-in and makes chosen
# solves fail, return NaN, run past solver.time_cap or run `factor` times slower
# (mode slowdown, the regression injector; see fault_slowdown.yaml) (hoverform/solvers/fault.py).
#   python -m bench solver=fault solver.options.rate=0.1 solver.options.seed=0,1,2
#   python -m bench solver=fault 'solver.options.fail_at=[5,6]' solver.options.mode=nan
#   python -m bench solver=fault solver.options.mode=slow solver.time_cap=0.05
#   python -m bench solver=fault solver.options.mode=slowdown solver.options.factor=2 solver.label=sqp
defaults:
  - /schema/solver@_here_
  - _self_

name: fault
options:
  inner: sqp          # the wrapped plug-in (any solver name)
  inner_options:      # its solver.options
    qpsol: qrqp
    qpsol_options: {}
  fail_at: []         # steps that always get a fault
  rate: null          # probability of a fault on every other step (null: 0; 1 for mode slowdown)
  seed: 0             # of the rate draws (numpy default_rng)
  mode: fail          # fail | nan | slow | slowdown
  factor: 1.5         # mode slowdown: the solve lasts factor x the inner solve time
