# hoverform.config.MpcConfig's defaults (every field and its units are documented
# there): Table 4-2 where it fits the MVWT craft (K_d = 1, H = 0.5 m, Ts = 0.2 s),
# K_u, K_U, K_dd and N retuned by the library (the thesis's own values: mpc=thesis).
# horizon in m (spatial formulation); time_horizon in s for the time formulation
# (null: horizon / reference.u_ref); collocate_initial null: each formulation's
# measured choice (space: no, time: yes); input_scale actuator: the input-rate term
# relative to the MVWT actuators the weights were tuned on.
defaults:
  - /schema/mpc@_here_
  - _self_

name: default           # a label for results (the preset), not a setting
