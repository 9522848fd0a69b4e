# The setting chosen by `curvtrack tune` (trial 68) on path circle.
# `curvtrack track best.yaml` reproduces the metrics tuning reported.
name: tune_circle_5mm_best_circle
mechanism:
  type: rr
  l1: 500.0
  l2: 500.0
  elbow: positive
path:
  type: circle
  name: circle
  center:
  - 500.0
  - 300.0
  radius: 200.0
  start_deg: 0.0
  sweep_deg: 360.0
tracker:
  position_error_limit: 0.7442079364611267
  tangential_error_limit_deg: 2.9327990841455196
  speed_ratio_limit: 5.391816616964045
  increment_large_deg: 1.6301713355566798
  increment_small_deg: 0.9641939918847083
  curvature_limit: 0.005840117069503835
  curvature_rate_limit: 0.004161547756304619
  theta_gain: 0.8404085961880767
  max_steps: 5000
  initial_driving: lambda
  approach_tangent: current
  step_rule_measure: geometric
  step_rule_lookahead: 0.0
  tangent_estimate: taylor
  boundary_margin: 0.1
