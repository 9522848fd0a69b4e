# The paper's arm (Ambike & Schmiedeler 2008, Section 4: l1 = l2 = 500 mm) tracking a
# waypoint spline read from a CSV file (columns x, y in mm): a wavy arc about 700 mm from
# the base, from the +x axis to the +y axis. Tracker settings: Table 1.
name: waypoints_csv
mechanism:
  type: rr
  l1: 500.0   # mm
  l2: 500.0   # mm
  elbow: positive
path:
  type: waypoints
  name: wavy_arc
  file: data/waypoints.csv   # relative to this file's directory
