# @package _global_
# Every vehicle preset x formation kind (default sizes) x node family on the thesis
# path (nominal case) with ipopt and rti_daqp (issue "The formation holds at every
# size...", item 5): python -m bench +experiment=presets hydra/launcher=joblib
experiment:
  name: presets
  description: vehicle presets x formation kinds x node families, nominal case, ipopt and rti_daqp
  studies:
    presets:
      scenario: nominal
      vehicle: mvwt,mvwt_heavy,micro
      formation: triangle,line,wedge,grid,column
      mpc.nodes: lgl,cgl,lgr
      solver: ipopt,rti_daqp
      log_rerun: false
