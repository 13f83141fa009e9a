# offset: exact (true projection, default) | approximated (switch points + cubic, 4-1-1;
# up to 8 cm off for members ahead of V_c on the thesis path).
# Speeds in m/s; start_speed: the minimum speed craft start from (spec 5).
offset: exact
# speed: rigid (the slot's speed along the rigid sweep, spec erratum 10) | thesis
# (Algorithm 3's u_ref (1 - kappa d), jumps spread over `transition` m).
speed: rigid
# kink_speed: V_c slows at curvature switches so that no slot velocity jumps by more
# than this (m/s); null: no slow-down (hoverform.reference.kink_dips)
kink_speed: 0.06
u_ref: 0.3
start_speed: 0.05
transition: 0.2
