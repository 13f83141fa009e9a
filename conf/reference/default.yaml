# hoverform.config.ReferenceConfig's defaults. offset: exact (true projection) |
# approximated (switch points + cubic, 4-1-1; up to 8 cm off for members ahead of
# V_c on the thesis path). speed: rigid (the slot's speed along the rigid sweep,
# spec erratum 10) | thesis (Algorithm 3's u_ref (1 - kappa d), jumps spread over
# `transition` m). kink_speed: V_c slows at curvature switches so that no slot
# velocity jumps by more than this (m/s; null: no slow-down). Speeds in m/s;
# start_speed: the minimum speed craft start from (spec 5).
defaults:
  - /schema/reference@_here_
  - _self_
