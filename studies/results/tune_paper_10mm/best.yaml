# The setting chosen by `curvtrack tune` (trial 299) on path paper.
# `curvtrack track best.yaml` reproduces the metrics tuning reported.
name: tune_paper_10mm_best_paper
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
  position_error_limit: 0.6716495579444861
  tangential_error_limit_deg: 9.92338997077327
  speed_ratio_limit: 34.841452266360825
  increment_large_deg: 3.977225238702974
  increment_small_deg: 0.6183709873314729
  curvature_limit: 0.0031473081836150083
  curvature_rate_limit: 0.0037138550513267023
  theta_gain: 0.14237958569097026
  max_steps: 5000
  initial_driving: lambda
  approach_tangent: current
  step_rule_measure: geometric
  step_rule_lookahead: 0.0
  tangent_estimate: taylor
  boundary_margin: 0.1
