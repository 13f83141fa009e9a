# hoverform.vehicle.PRESETS["mvwt"] (the default VehicleParams)
defaults:
  - schema
  - _self_

name: mvwt
