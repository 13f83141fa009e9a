# Algorithm 4 (bounded form), Table 4-2 defaults. K1: slow-down gains of the
# members (a list is assigned in order and repeats over larger formations; a
# scalar applies to all), K1_c: V_c's. K2: magnitude, signed + for members
# ahead of V_c and - behind (or a per-member list).
name: default           # a label for results (the preset), not a setting
enabled: true
error: along_track   # along_track | ekc (the thesis's E_kc)
t1: 0.4
t2: 0.1
K1: [2.8, 2.9, 3.1]
# K1_c: V_c's slow-down in the slow band (1 - K1_c t2 = 0.65). Measured on the line
# start (ipopt, sqp, rti_daqp alike), the path length to 5 cm: 3.0 -> 0.679 m, 3.5 ->
# 0.555 m, 4.0 -> 0.588 m, 4.5 -> 0.625 m (thesis: 0.6314 m). Not monotone: a deeper
# slow-down lets the members that must fall back (drag alone brakes a hovercraft)
# reach their slots sooner, but past 3.5 the leading member overshoots when the
# updater returns to track. Nominal runs never enter the slow band.
K1_c: 3.5
K2: 10.0
# Stated departures from Algorithm 4 (hoverform/updater.py): keep the K2 shape
# term in the slow-down band; clip the speed factors to [factor_min, factor_max]
# (factor_max: null for none). t1/t2 always act on the vector formation error.
slow_shape: true
factor_min: 0.5
factor_max: 1.5
