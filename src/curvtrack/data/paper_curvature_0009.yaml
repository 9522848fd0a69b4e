# The example of Ambike & Schmiedeler (2008), Section 4, with Table 1's parameters but the
# first variation of the text: "with a limit magnitude of 0.0009 for both parameters,
# compared with the original value of 0.0015, the path is traversed in 188 steps, with the
# overshoot reduced to 4.8%". Lengths in mm, angles in degrees.
name: paper_curvature_0009

mechanism:
  # Section 4: "The linkage geometry is defined by the link lengths l1 = l2 = 500 mm.
  # The initial pose ... lambda0 = -10 deg and mu0 = 20 deg in the global frame."
  # lambda is the absolute angle of link 1, mu the elbow angle relative to link 1, so C
  # starts at (500 (cos 10 deg + cos 10 deg), 0) = (984.81, 0.00) mm, on the path.
  type: rr
  l1: 500.0
  l2: 500.0
  lambda0_deg: -10.0
  mu0_deg: 20.0

path:
  # Section 4: y = -1e-6 x^3 + 1e-5 x^2 - 1e-3 x + 946.4 (coefficients c0, c1, c2, c3),
  # travelled towards decreasing x from C's start. x_end = -300 mm lies past the reach
  # (the path leaves the disk of radius l1 + l2 near x = -260 mm), so the run ends at the
  # workspace boundary, as in the paper ("a 1.7 m long desired path").
  type: polynomial
  name: paper
  coefficients: [946.4, -1.0e-3, 1.0e-5, -1.0e-6]
  x_start: 984.807753012208   # 500 (cos(-10 deg) + cos(10 deg))
  x_end: -300.0

tracker:
  # Table 1, "Algorithm parameters for tracking example path", but for the curvature limits.
  position_error_limit: 10.0          # permissible position error, mm
  tangential_error_limit_deg: 5.0     # permissible tangential error, deg
  speed_ratio_limit: 25.0             # second-order speed ratio limit
  increment_large_deg: 1.5            # drive angle increment, deg: 1.5 ...
  increment_small_deg: 0.5            # ... or 0.5 where the curvature properties are high
  curvature_limit: 0.0009             # 1/mm; Table 1: 0.0015
  curvature_rate_limit: 0.0009        # 1/mm^2; Table 1: 0.0015
  theta_gain: 0.5                     # theta_new = theta_cr / 2
  max_steps: 5000                     # a cap only; the paper's run takes 115 steps
  # The choices the paper leaves open (see TrackerSettings and the notes).
  initial_driving: lambda
  approach_tangent: current
  step_rule_measure: geometric
  step_rule_lookahead: 0.0            # mm
  tangent_estimate: taylor
  boundary_margin: 0.1                # mm
