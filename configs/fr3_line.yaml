# Franka Research 3 (franky-sim's MJCF, robots/installed_packages.yaml) with
# the manufacturer's joint limits (profile fr3): the flange draws a 60 cm
# line across the table, its orientation held, on a time-law of 10 m/s and
# 100 m/s^2, far too fast: the third-order scaler runs, and every command
# is one the FR3's controller accepts. The path starts away from
# franka-sim's home posture (q = [0, 0, 0, -1.57, 0, 1.57, 0.785]):
# `trajscale franka` approaches it first.
name: fr3_line
description: FR3 with its published limits, Cartesian line of the flange far too fast.

# The torque rate is planned 10 % below the FR3's 1000 N m/s: libfranka
# judges the torque sent, the command less g(q), whose rate also holds the
# change of g along the motion, and the robot aborts a command at 1000 N m/s.
robot:
  urdf: fr3
  limits: {profile: fr3, torque_rate: 900}   # [N m/s]

path:
  type: cartesian_line
  q_start: [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]   # [rad]
  start: [0.45, -0.3, 0.45]     # [m], world frame
  end: [0.45, 0.3, 0.45]        # [m]
  orientation: fixed
  samples: 100

time_law:
  type: trapezoidal
  x_final: 0.6                  # [m]
  v_max: 10.0                   # [m/s]
  a_max: 100.0                  # [m/s^2]

# 30 rad/s, not 50: on franka-sim (the FR3 served, both reflexes armed) the
# torque-rate stage held the command in 87 % of the periods on the path at
# 50 rad/s, joints 1 and 3 (axes nearly aligned at q2 = -0.3) riding it in a
# limit cycle (7.2e-3 rad, or joint_velocity_violation after the arrival);
# at 30 rad/s in 16 to 28 %, 0.8e-3 to 3.2e-3 rad from the measured state.
# Offline, a command two periods late does the same at 50 rad/s (4.2e-3 rad),
# three trip the torque range; franka-sim's figures fit a delay of about two.
controller:
  bandwidth: 30
  period: 1.0e-3

simulation:
  duration: 1.5
