# hoverform.config.MpcConfig defaults: Table 4-2 where it fits the MVWT craft
# (K_d = 1, H = 0.5 m, Ts = 0.2 s), K_u, K_U, K_dd and N retuned by the library
# (the thesis's own values: mpc=thesis). horizon in m (spatial formulation);
# time_horizon in s for the time formulation (null: horizon / reference.u_ref).
name: default           # a label for results (the preset), not a setting
formulation: spatial    # spatial | time
nodes: lgl              # lgl | cgl | lgr | lg | radau (the last two: node 0 is no collocation point)
n_points: 7
horizon: 0.5
time_horizon: null
sample_time: 0.2
warm_start: true
K_d: 1.0
K_u: 0.6
K_U: 0.0001
K_dd: 0.1
K_p: 1.0
sdot_min: 0.01
decomposition: central  # central | per_vehicle
# collocate the dynamics at node 0 as well as fixing the initial state (B-8 as
# written: true) or not (false); null: each formulation's measured choice, false
# in space (see hoverform/ocp/spatial.py), true in time (MpcConfig.collocates_initial)
collocate_initial: null
# the input-rate term K_U |dU/ds|^2: si (N/m as eq. 3-5 reads) | actuator (inputs
# relative to the MVWT actuators the weights were tuned on: same as si for mvwt)
input_scale: actuator
