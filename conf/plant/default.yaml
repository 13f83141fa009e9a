# hoverform.config.PlantConfig's defaults: the simulated craft, RK4 with `substeps`
# per sample time, no model mismatch. Mismatch (the controller keeps the nominal
# vehicle model): the plant's mass m times mass_scale, its drag du, dv, dr times
# drag_scale, and Gaussian noise of standard deviation position_noise (m) on the
# measured x, y of every member, seeded from the top-level `seed`. Figures use the
# true state.
defaults:
  - /schema/plant@_here_
  - _self_
