# The paper's path with the paper's own accuracy: the fewest steps with a maximum position
# error of at most 10 mm (Table 1's limit) over the whole reachable path.
name: tune_paper_10mm
base: ../configs/paper_table1.yaml
parameters:
  tracker.position_error_limit: {low: 0.5, high: 15.0}
  tracker.tangential_error_limit_deg: {low: 1.0, high: 15.0}
  tracker.speed_ratio_limit: {low: 2.0, high: 200.0, log: true}
  tracker.increment_large_deg: {low: 1.0, high: 4.0}
  tracker.increment_small_deg: {low: 0.1, high: 1.0}
  tracker.curvature_limit: {low: 0.0001, high: 0.01, log: true}
  tracker.curvature_rate_limit: {low: 1.0e-7, high: 0.01, log: true}
  tracker.theta_gain: {low: 0.1, high: 1.0}
tune:
  objectives: [{metric: steps, direction: minimize}]
  constraints: ["max_position_error <= 10", "coverage >= 0.99"]
  sampler: {type: tpe, seed: 1}
  trials: 300
