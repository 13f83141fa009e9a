# hoverform.vehicle.PRESETS["mvwt"] (the default VehicleParams)
defaults:
  - /schema/vehicle@_here_
  - _self_

name: mvwt
