# Primary config of the bench app (`python -m bench`). See bench/app.py for how
# a sweep is expanded, validated and launched.
#
# Run keys (scenario, vehicle, formation, reference, mpc, velocity_updater,
# solver, plant, max_steps) are hoverform.config.RunConfig's fields, one to one.
# The other top-level keys are bench-only and never reach hoverform.
defaults:
  - scenario: nominal
  - vehicle: mvwt
  - formation: triangle
  - reference: default
  - mpc: default
  - velocity_updater: default
  - solver: ipopt
  - plant: default
  - _self_

max_steps: 2000

# ---- bench-only keys ------------------------------------------------------
task: run           # run: the closed loop; size: only build the NLP and count it
viewer: false       # spawn a rerun viewer for each run
redo: false         # ignore existing complete results (resume is the default)
retry_failed: false # on resume, run again the jobs whose record says failed
reuse: current      # on resume, keep records of this hoverform source only (code_hash); stale: of any code
log_rerun: true     # write run.rrd in each job folder
seed: 0             # seeds Python's and NumPy's global generators before each job
study: null         # set by bench for the jobs of an experiment (+experiment=NAME)
experiment: null    # an experiment preset sets {name, description, studies, repeat}
rep: null           # set by bench for the repetitions of an experiment with repeat > 1

hydra:
  mode: MULTIRUN
  job:
    name: bench
    chdir: false
  run:
    dir: results/run_${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: results/${now:%Y-%m-%d_%H-%M-%S}
    # bench sets the subdir of every job to the names of its override choices
    # (e.g. solver-sqp_mpc.n_points-5); this is only the fallback.
    subdir: job${hydra.job.num}
  help:
    app_name: bench
    header: |
      bench: solver and parameter studies of spatial MPC for hovercraft formations (hoverform).
      python -m bench [key=value ...] runs a sweep (comma lists sweep: solver=ipopt,sqp);
      python -m bench +experiment=thesis runs every study of the report. See conf/README.md.
    footer: |
      Results go to hydra.sweep.dir (default results/<date>_<time>), one folder per job.
      Powered by Hydra (https://hydra.cc); --hydra-help shows Hydra's own help.
  sweeper:
    # the default study: the solver comparison. A command-line solver=... wins.
    params:
      solver: ipopt,sqp
