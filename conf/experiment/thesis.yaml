# @package _global_
# Every study the report needs (spec 10), in one sweep dir:
#   python -m bench +experiment=thesis
# bench expands each study into its own cartesian sweep (values as on the
# command line: comma lists sweep) and runs the union; job folders are named
# study-<name>_<key>-<value>_... Command-line overrides apply to every study
# and win over a study's own value for the same key. hydra.sweeper.params (the
# default solver list) does not apply inside an experiment.
experiment:
  name: thesis
  description: thesis comparisons (4-1-2 .. 4-2-3) and the NLP-size study (Table 3-1)
  studies:
    solvers:                     # 4-1-2: solver comparison, nominal case
      solver: ipopt,sqp
    offset:                      # Table 4-3: actual (exact) vs approximated offset
      reference.offset: exact,approximated
    warm_start:                  # 4-1-4: warm vs cold start
      mpc.warm_start: true,false
    updater:                     # 4-1-3: velocity updater on/off
      velocity_updater.enabled: true,false
    cases:                       # 4-2: the three test cases
      scenario: disturbance,line_start,failure
    thesis_config:               # Table 4-2 weights with Algorithm 4 (velocity_updater=thesis), beside the defaults
      mpc: thesis
      velocity_updater: thesis
      scenario: nominal,disturbance,line_start
      solver: ipopt,sqp
    transcription_b8:            # the dynamics collocated at node 0 too (B-8 as written)
      mpc.collocate_initial: true
      mpc.nodes: lgl,cgl,lgr
      scenario: nominal,line_start
    transcription:               # node 0 only carries the initial state (default), and the textbook
      mpc.collocate_initial: false   # families whose initial point is no collocation point (lg, radau)
      mpc.nodes: lgl,cgl,lgr,lg,radau
      scenario: nominal,line_start
    size:                        # Table 3-1: NLP sizes, spatial vs time domain
      task: size
      formation.kind: line
      formation.size: 1,2,4,8,16,32,64
      mpc.formulation: spatial,time
