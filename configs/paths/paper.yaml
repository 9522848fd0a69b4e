# A path-only config: the desired path of Ambike & Schmiedeler (2008), Section 4,
# y = -1e-6 x^3 + 1e-5 x^2 - 1e-3 x + 946.4 (coefficients c0, c1, c2, c3; mm), travelled
# towards decreasing x from the start of the paper's run. x_end = -300 mm lies past the
# reach of the paper's arm, so a run ends at the workspace boundary.
type: polynomial
name: paper
coefficients: [946.4, -1.0e-3, 1.0e-5, -1.0e-6]
x_start: 984.807753012208   # 500 (cos(-10 deg) + cos(10 deg)) mm
x_end: -300.0               # mm
