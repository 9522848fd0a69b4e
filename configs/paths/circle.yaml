# A path-only config: a closed circle, one counter-clockwise loop from its rightmost
# point. Radius 200 mm about (500, 300) mm: 383 to 783 mm from the base, inside the reach
# of the paper's arm (l1 = l2 = 500 mm).
type: circle
name: circle
center: [500.0, 300.0]   # mm
radius: 200.0            # mm
start_deg: 0.0           # the start (700, 300) mm, angle about the centre from +x
sweep_deg: 360.0         # counter-clockwise; 360 closes the loop
