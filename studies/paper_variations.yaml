# The paper's three runs of Section 4 as a list design: Table 1 and its two variations.
# `curvtrack sweep studies/paper_variations.yaml` reproduces the README's table.
name: paper_variations
base: ../configs/paper_table1.yaml
design:
  type: list
  runs:
    - {tracker.position_error_limit: 10.0, tracker.curvature_limit: 0.0015, tracker.curvature_rate_limit: 0.0015}
    - {tracker.position_error_limit: 10.0, tracker.curvature_limit: 0.0009, tracker.curvature_rate_limit: 0.0009}
    - {tracker.position_error_limit: 3.0, tracker.curvature_limit: 0.0015, tracker.curvature_rate_limit: 0.0015}
metric: max_position_error
