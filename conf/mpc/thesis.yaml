# Eq. 3-5 with Table 4-2's weights: K_d = 1, K_u = 1/12, K_U = 1/100, N = 5,
# H = 0.5 m, Ts = 0.2 s, and no K_dd term (the library's defaults, mpc=default,
# retune K_u, K_U, K_dd and N for the MVWT craft). The transcription is the
# library's (node 0 not collocated: B-8's residual there makes a slow craft
# under-act; mpc.collocate_initial=true restores it); with velocity_updater=thesis
# it completes the nominal, disturbance and line-start cases with ipopt and sqp
# (report, thesis_config study).
defaults:
  - default
  - _self_

name: thesis

n_points: 5
K_u: 0.08333333333333333   # 1/12
K_U: 0.01
K_dd: 0.0
