# Algorithm 4 as the thesis writes it, with Table 4-2's gains: the shaping
# error is E_kc, K2 = +10 for V1 (ahead of V_c) and -10 for V2, V3 (behind),
# K1 = (2.8, 2.9, 3.1), bounded slow-down (1 - K1 t2) u_r. Stated departures:
# - K1_c: Table 4-2 has no K1 for V_c, which Algorithm 4 also slows; 2.9, the
#   members' middle value;
# - slow_shape: the K2 shape term stays on in the slow-down band (line 8
#   drops it; the thesis's own line start, at E_m = 0.3464 m > t2, needs it);
# - t1 and t2 act on the vector error (>= |E_kc|: every thesis stop is kept,
#   and a sideways drift is seen too);
# - factor_min/factor_max 0.5/1.5, as the defaults: unclipped, E_kc with K2 = -10
#   commands V2 to a standstill after the disturbance case's sideways push
#   (factor 1 - 10 x 0.1 = 0) and the formation shears until t1 (measured: off).
defaults:
  - default
  - _self_

name: thesis

error: ekc
K1: [2.8, 2.9, 3.1]
K1_c: 2.9
K2: 10.0              # signed by position: +10 for V1 (ahead), -10 for V2, V3 (behind)
slow_shape: true
factor_min: 0.5
factor_max: 1.5
