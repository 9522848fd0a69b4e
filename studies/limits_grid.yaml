# Position error limit against the large increment, on the paper's path and on a sine-like
# waypoint path: a 6 x 6 grid, drawn as heatmaps.
name: limits_grid
base: ../configs/paper_table1.yaml
design: {type: grid}
parameters:
  tracker.position_error_limit: [2, 3, 5, 7, 10, 15]
  tracker.increment_large_deg: {low: 0.5, high: 3.0, step: 0.5}
paths: [../configs/paths/paper.yaml, ../configs/paths/sine.yaml]
metric: steps
