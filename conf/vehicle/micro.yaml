# hoverform.vehicle.PRESETS["micro"]. Supported with mpc.nodes=lgr only (hoverform.vehicle.UNSUPPORTED):
# every formation kind inside 5 cm (2.6-4.6 cm) with lgr; with lgl it ends off, with cgl up to 10 cm.
defaults:
  - /schema/vehicle@_here_
  - _self_

name: micro
m: 0.0583
Iz: 8.8e-05
du: 0.0271
dv: 0.0271
dr: 4.62e-05
tau1_max: 0.03
tau2_max: 0.0004
source: 58 g micro hovercraft (published set quoted in the spec)
