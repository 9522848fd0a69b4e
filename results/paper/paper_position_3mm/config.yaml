name: paper_position_3mm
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
  position_error_limit: 3.0
  tangential_error_limit_deg: 5.0
  speed_ratio_limit: 25.0
  increment_large_deg: 1.5
  increment_small_deg: 0.5
  curvature_limit: 0.0015
  curvature_rate_limit: 0.0015
  theta_gain: 0.5
  max_steps: 5000
  initial_driving: lambda
  approach_tangent: current
  step_rule_measure: geometric
  step_rule_lookahead: 0.0
  tangent_estimate: taylor
  boundary_margin: 0.1
