# Algorithm 4 as the thesis writes it, with Table 4-2's gains: the shaping
# error is E_kc, K2 = +10 for V1 (ahead of V_c) and -10 for V2, V3 (behind),
# K1 = (2.8, 2.9, 3.1), bounded slow-down (1 - K1 t2) u_r. Stated departures:
# - K1_c: Table 4-2 has no K1 for V_c, which Algorithm 4 also slows; 2.9, the
#   members' middle value;
# - slow_shape: the K2 shape term stays on in the slow-down band (line 8
#   drops it; the thesis's own line start, at E_m = 0.3464 m > t2, needs it);
# - t1 and t2 act on the vector error (>= |E_kc|: every thesis stop is kept,
#   and a sideways drift is seen too);
# - factor_min/factor_max 0.8/1.5: unclipped, E_kc with K2 = -10 commands V2 to
#   a standstill after the disturbance case's sideways push (factor
#   1 - 10 x 0.1 = 0) and the formation shears until t1 (measured: off). With the
#   defaults' 0.5 the pushed V2 is slowed to half speed, and with the thesis's
#   small K_u (1/12) its plan then prefers to stay slow at a 0.6 rad heading
#   error than to turn and catch up: off with ipopt and sqp (Dec 2026, after the
#   cold-start retry and the heading bound; before them ipopt completed it by a
#   hair). Measured with ipopt and sqp, factor_min 0.7: sqp off; 0.8: nominal,
#   disturbance and line start all complete (nominal 0.025 m, disturbance
#   0.148 m), at the price of a slower line start (0.74 m to 5 cm at d872795, where
#   the reference tables' kinks became nodes; 1.10 m before, 0.75 m at 0.5).
defaults:
  - default
  - _self_

name: thesis

error: ekc
K1: [2.8, 2.9, 3.1]
K1_c: 2.9
K2: 10.0              # signed by position: +10 for V1 (ahead), -10 for V2, V3 (behind)
slow_shape: true
factor_min: 0.8
factor_max: 1.5
