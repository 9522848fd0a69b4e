# The paper's arm (Ambike & Schmiedeler 2008, Section 4: l1 = l2 = 500 mm) tracking a
# closed circle with the tracker settings of Table 1. The arm starts at the circle's start
# by inverse kinematics, elbow angle mu in (0, 180) deg.
name: circle_loop
mechanism:
  type: rr
  l1: 500.0   # mm
  l2: 500.0   # mm
  elbow: positive
path:
  type: circle
  name: circle
  center: [500.0, 300.0]   # mm
  radius: 200.0            # mm
  start_deg: 0.0
  sweep_deg: 360.0         # one counter-clockwise loop
tracker: {}                # Table 1 (the TrackerSettings defaults)
