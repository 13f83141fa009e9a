# @package _global_
# The trade-off map (report section "Trade-off"):
#   python -m bench +experiment=tradeoff hydra/launcher=joblib hydra.sweep.dir=results/tradeoff_runs
#   python -m bench.report results/thesis_runs ... results/tradeoff_runs --out results/thesis
# Collocation points N, horizon H (m) and node family, with ipopt, sqp and rti_daqp, on
# the nominal and disturbance cases; and the robustness of the default controller and
# of the thesis configuration to plant mismatch.
#
# Design (budget: <= 30 min with the joblib launcher on 2 cores; one job takes ~3 s of
# wall time there, so the full grid of 9 N x 5 H x 3 families x 3 solvers x 2 cases =
# 810 jobs, ~40 min, is not affordable):
# - map: the thesis's family (lgl) on the full N x H grid, N = 3, 4, 5, 6, 7, 9, 11 (every
#   value up to 7, where the error changes fastest, then every other) and H = 0.3 ... 1.5 m:
#   every main effect of N and H and their interaction N x H, per solver and case, and the
#   heatmaps. It holds the thesis's choice (N = 5, H = 0.5 m) and the default (N = 7, 0.5 m).
# - family: cgl and lgr on N = 3, 5, 7, 9, 11 x H = 0.3, 0.5, 1.0 m. With map's lgl points
#   at the same (N, H) this is a full family x N x H factorial on that sub-grid: the family's
#   main effect and its interactions with N and with H (short horizons, where runs fail).
# - robustness, robustness_thesis: the default controller, then the thesis configuration
#   (mpc=thesis velocity_updater=thesis; two studies, since a study's sweep is a cartesian
#   product and the two presets go together), nominal case, the plant's mass and drag at
#   0.8, 1.0 and 1.2 times the model's and position noise of 0, 5 and 10 mm (seeded by `seed`).
# Failed and switched-off runs are points of the map: a job that fails never stops the sweep.
experiment:
  name: tradeoff
  description: N x H x node family x solver (nominal, disturbance), and robustness to plant mismatch
  studies:
    map:
      mpc.nodes: lgl
      mpc.n_points: 3,4,5,6,7,9,11
      mpc.horizon: 0.3,0.5,0.75,1.0,1.5
      solver: ipopt,sqp,rti_daqp
      scenario: nominal,disturbance
    family:
      mpc.nodes: cgl,lgr
      mpc.n_points: 3,5,7,9,11
      mpc.horizon: 0.3,0.5,1.0
      solver: ipopt,sqp,rti_daqp
      scenario: nominal,disturbance
    robustness:
      plant.mass_scale: 0.8,1.0,1.2
      plant.drag_scale: 0.8,1.0,1.2
      plant.position_noise: 0.0,0.005,0.01
    robustness_thesis:
      mpc: thesis
      velocity_updater: thesis
      plant.mass_scale: 0.8,1.0,1.2
      plant.drag_scale: 0.8,1.0,1.2
      plant.position_noise: 0.0,0.005,0.01
