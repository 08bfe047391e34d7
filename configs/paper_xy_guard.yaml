# The paper's Section IV case with the look-ahead velocity guard on: the
# filter caps xdot+ by the controllable velocity profile one period ahead,
# and x stops exactly at 2 pi instead of overshooting it.
name: paper_xy_guard
description: The paper's case with the look-ahead guard and the exact stop at 2 pi.

robot:
  urdf: prismatic_xy            # robots/prismatic_xy.urdf: 15 N, 0.65 m/s limits

path:                           # Gamma(x) = center + axis_a cos x + axis_b sin x
  type: ellipse
  center: [0.4, 0.0]            # [m]
  axis_a: [-0.4, 0.0]           # Gamma_1 = 0.4 (1 - cos x)
  axis_b: [0.0, 0.8]            # Gamma_2 = 0.8 sin x
  x_final: 2*pi                 # [rad]

time_law:                       # (32): r(t) = sum c_i t^i on each piece [rad]
  type: piecewise_polynomial
  pieces:
    - {until: 2.0, coeffs: [0, 0, pi/12]}
    - {until: 6.0, coeffs: [-pi/3, pi/3]}
    - {until: 8.0, coeffs: [2*pi/3, pi/6]}

controller:
  kp: [200, 200]                # [N/m]
  kv: [60, 60]                  # [N s/m]
  period: 1.0e-3                # [s], controller and filter

filter:
  guard: true                   # look-ahead velocity guard, exact stop at 2 pi

simulation:
  duration: 10.0                # [s]
  max_step: 1.0e-4              # [s], Runge-Kutta step
  noise:                        # used with --noise: uniform, half peak-to-peak
    q: 0.01                     # [m]   (2e-2 m peak to peak)
    q_dot: 0.04                 # [m/s] (8e-2 m/s peak to peak)
    seed: 1
