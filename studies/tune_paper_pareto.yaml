# Accuracy against computational load on the paper's path, the trade-off of its Section 4:
# minimise both the steps and the maximum position error, full coverage required.
name: tune_paper_pareto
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
  objectives:
    - {metric: steps, direction: minimize}
    - {metric: max_position_error, direction: minimize}
  constraints: ["coverage >= 0.99"]
  sampler: {type: nsga2, seed: 1, population_size: 40}
  trials: 400
