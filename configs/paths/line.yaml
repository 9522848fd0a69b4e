# A path-only config: a straight segment across the workspace of the paper's arm
# (l1 = l2 = 500 mm), 806 mm from the base at its ends and 495 mm at its closest.
type: line
name: line
start: [800.0, -100.0]   # mm
end: [-100.0, 800.0]     # mm
