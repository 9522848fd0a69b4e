# The Table 1 parameters varied around the paper's values, on the paper's path: a scrambled
# Sobol design of 1024 settings. Which parameters matter, and what does accuracy cost?
name: table1_neighbourhood
base: ../configs/paper_table1.yaml
design: {type: sobol, samples: 1024, seed: 1}
parameters:
  tracker.position_error_limit: {low: 3.0, high: 15.0}
  tracker.tangential_error_limit_deg: {low: 2.0, high: 10.0}
  tracker.speed_ratio_limit: {low: 5.0, high: 125.0, log: true}
  tracker.increment_large_deg: {low: 1.0, high: 3.0}
  tracker.increment_small_deg: {low: 0.25, high: 1.0}
  tracker.curvature_limit: {low: 0.0005, high: 0.003, log: true}
  tracker.theta_gain: {low: 0.2, high: 0.9}
metric: steps
