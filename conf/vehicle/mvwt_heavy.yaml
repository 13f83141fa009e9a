# hoverform.vehicle.PRESETS["mvwt_heavy"]
defaults:
  - /schema/vehicle@_here_
  - _self_

name: mvwt_heavy
m: 5.5
Iz: 0.05
source: MVWT with payload, m = 5.5 kg (Aguiar, Cremean, Hespanha)
