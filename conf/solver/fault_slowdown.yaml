# The regression injector (issue 11): the fault plug-in in mode slowdown, standing
# in for sqp (label sqp: records say solver sqp and bench.track names the figures
# solver-sqp), every solve slowed 1.5x: it sleeps (factor - 1) x the sqp solve time.
#   python -m bench +experiment=nightly solver=ipopt,fault_slowdown,rti_daqp hydra.sweep.dir=/tmp/slow
#   python -m bench.track /tmp/slow        # must report solve-time regressions of sqp
# Outside a list of solvers, the same from fault.yaml on the command line:
#   python -m bench solver=fault solver.options.inner=sqp solver.options.mode=slowdown \
#       solver.options.factor=1.5 solver.label=sqp
# Keep max_iter .. time_cap and inner_options equal to sqp.yaml's, so that only the
# sleep differs from the solver it stands in for.
defaults:
  - /schema/solver@_here_
  - _self_

name: fault
label: sqp            # the wrapped solver's results name
options:
  inner: sqp
  inner_options:      # sqp.yaml's options
    qpsol: qrqp
    hessian: gauss-newton
    qpsol_options: {}
  fail_at: []
  rate: null          # null: every step (mode slowdown)
  seed: 0
  mode: slowdown
  factor: 1.5         # solve time = factor x the sqp solve time
