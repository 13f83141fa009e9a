# @package _global_
# Step time and NLP size against formation size (the measured Table 3-1 / Fig. 3-13):
#   python -m bench +experiment=scaling
# Grids of 1 .. 1024 members on the thesis U-turn fitted to the formation
# (scenario=scaling, radius 5x the largest member distance). Every run flies
# the whole path (max_steps is a budget above the longest run), so its max
# formation error covers both turns. The NLP solvers and the time-domain
# baseline stop at 16 members (sqp at 8): their steps grow to seconds.
experiment:
  name: scaling
  description: grids of 1..1024 members, fast solver vs NLP solvers and the time-domain baseline
  studies:
    fast:
      scenario: scaling
      formation: grid
      formation.size: 1,2,4,8,16,32,64,128,256,512,1024
      solver: rti_daqp
      max_steps: 4000          # to the end of the path at every size (the 1024 grid: ~3900 steps)
      log_rerun: false
    kinds:                     # every other formation kind at 16 and 64 members (a 256-member line
      scenario: scaling        # needs a 382 m radius: 20 000 steps for its first turn)
      formation: line,wedge,column
      formation.size: 16,64
      solver: rti_daqp
      max_steps: 4000
      log_rerun: false
    nlp:                       # to the end of the path
      scenario: scaling
      formation: grid
      formation.size: 1,2,4,8,16
      solver: ipopt
      max_steps: 4000
      log_rerun: false
    nlp_sqp:                   # sqp takes ~1 s per step at 16 members: up to 8
      scenario: scaling
      formation: grid
      formation.size: 1,2,4,8
      solver: sqp
      max_steps: 4000
      log_rerun: false
    time_domain:
      scenario: scaling
      formation: grid
      formation.size: 1,2,4,8,16
      mpc.formulation: time
      solver: ipopt             # the time-domain OCP couples craft: no per-craft blocks for RTI
      max_steps: 4000
      log_rerun: false
    sizes:                     # NLP sizes of both formulations (Table 3-1), no closed loop
      task: size
      formation: grid
      formation.size: 1,2,4,8,16,32,64,128,256,512,1024
      mpc.formulation: spatial,time
