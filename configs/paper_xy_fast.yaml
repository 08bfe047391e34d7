# The paper's robot and path with r(t) = 10 t rad, held at 2 pi: ten times
# what the robot can do. Without look-ahead the state runs past the
# torque-feasible velocity curve (U- > 0 from about 1.8 s). With the guard the
# run arrives within a fraction of a percent of TOPP-RA's minimum time
# (6.032 s) and stops exactly at 2 pi.
name: paper_xy_fast
description: Paper robot and path, r(t) = 10 t (10x too fast), guard on.

robot:
  urdf: prismatic_xy

path:
  type: ellipse
  center: [0.4, 0.0]            # [m]
  axis_a: [-0.4, 0.0]
  axis_b: [0.0, 0.8]
  x_final: 2*pi                 # [rad]

time_law:
  type: linear
  rate: 10.0                    # [rad/s]
  x_final: 2*pi                 # held there

controller:
  kp: [200, 200]                # [N/m]
  kv: [60, 60]                  # [N s/m]
  period: 1.0e-3                # [s]

filter:
  guard:
    margin: 0.02                # torque fraction kept for the feedback terms
    grid: 2000                  # points of the controllable-profile pre-pass

simulation:
  duration: 8.0                 # [s]
  max_step: 1.0e-4              # [s]
  noise: {q: 0.01, q_dot: 0.04, seed: 1}
