# offset: exact (true projection) | approximated (switch points + cubic, 4-1-1).
# Speeds in m/s; start_speed: the minimum speed craft start from (spec 5).
offset: approximated
# speed: rigid (the slot's speed along the rigid sweep, spec erratum 10) | thesis
# (Algorithm 3's u_ref (1 - kappa d), jumps spread over `transition` m).
speed: rigid
u_ref: 0.3
start_speed: 0.05
transition: 0.2
