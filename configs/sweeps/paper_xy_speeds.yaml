# Time-law speed sweep on the paper's case: the reference (32) run 1 to 10
# times faster (time_law.speed s: r_s(t) = r(s t)), with the paper's filter
# alone and with the look-ahead guard. Without the guard, a fast enough
# reference drives the state past the feasible region (infeasible steps,
# torque excess, the path lost); with it every speed arrives within the
# limits, near the offline optimum of 6.03 s.
#   trajscale sweep paper_xy_speeds
name: paper_xy_speeds
description: The paper's case at 1 to 10 times its time-law's speed, guard off and on.

base: paper_xy                  # configs/paper_xy.yaml (10 s simulated)

grid:
  filter.guard: [false, true]
  time_law.speed: [1, 1.5, 2, 3, 5, 10]
