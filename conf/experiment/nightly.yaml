# @package _global_
# The nightly performance study, tracked by bench.track (see README, "Performance tracking"):
#   python -m bench +experiment=nightly hydra.sweep.dir=results/nightly
#   python -m bench.track results/nightly --plot
# The thesis scenarios with the default solvers, and two scaling points.
# The solver list is the `solvers` anchor below, shared by both studies: add a
# solver there (one name per conf/solver/NAME.yaml), or for one night on the
# command line (`solver=ipopt,sqp,NAME` applies to every study). Keep ipopt in
# the list: bench.track times every solver against the same-run ipopt job.
# Scaling: 4- and 9-member grids (measured on 2 cores, Dec 2026: a 16-member
# grid takes ~0.15 s per ipopt solve and ~1 s per sqp solve, a 64-member grid
# ~1.2 s per ipopt solve, i.e. minutes per run; too long for a nightly).
# Job folders (and so tracked figure names) are study-<study>_<key>-<value>_...:
# renaming a study or a key renames its figures (regenerate the baseline).
# Timing: every job runs `repeat` times, interleaved (repetition 1 of every job, then
# repetition 2, ...: a burst of load on the machine hits every solver alike);
# bench.track takes, per step, the minimum solve time over the repetitions, and
# only then the median and max over the steps (folders end in _rep-<r>; the
# tracked figure names do not). ~1 min per repetition on 2 cores.
# The regression injector, sqp slowed 1.5x (bench.track must flag solver-sqp):
#   python -m bench +experiment=nightly solver=ipopt,fault_slowdown,rti_daqp hydra.sweep.dir=/tmp/slow
experiment:
  name: nightly
  repeat: 3
  description: thesis scenarios x default solvers, and grid formations of 4 and 9 members (bench.track)
  studies:
    cases:
      scenario: nominal,disturbance,line_start,failure
      solver: &solvers ipopt,sqp,rti_daqp
    scaling:
      scenario: scaling
      formation: grid
      formation.size: 4,9
      solver: *solvers
