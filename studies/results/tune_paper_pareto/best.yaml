# The setting chosen by `curvtrack tune` (trial 346) on path paper.
# `curvtrack track best.yaml` reproduces the metrics tuning reported.
name: tune_paper_pareto_best_paper
mechanism:
  type: rr
  l1: 500.0
  l2: 500.0
  lambda0_deg: -10.0
  mu0_deg: 20.0
path:
  type: polynomial
  name: paper
  coefficients:
  - 946.4
  - -0.001
  - 1.0e-05
  - -1.0e-06
  x_start: 984.807753012208
  x_end: -300.0
tracker:
  position_error_limit: 5.626255508685861
  tangential_error_limit_deg: 4.908571506155953
  speed_ratio_limit: 29.685785057608523
  increment_large_deg: 3.9087872449590235
  increment_small_deg: 0.604927197330139
  curvature_limit: 0.00701534560589534
  curvature_rate_limit: 0.00036109692751899925
  theta_gain: 0.7451907972685202
  max_steps: 5000
  initial_driving: lambda
  approach_tangent: current
  step_rule_measure: geometric
  step_rule_lookahead: 0.0
  tangent_estimate: taylor
  boundary_margin: 0.1
