# Named joint limits profiles: the manufacturers' published figures, for the
# limits URDF cannot express (acceleration, jerk, torque rate) and for the
# ones it gets wrong. A config uses one with `robot.limits: NAME`, or with
# `robot.limits: {profile: NAME, ...}` and overrides beside it. Every entry is
# loaded on its robot by the test suite.
#
#   robot:   the example-robot-data name it is meant for
#   joints:  its number of joints (checked at load)
#   limits:  per-joint values, as in robot.limits:
#            velocity [rad/s], acceleration [rad/s^2], jerk [rad/s^3],
#            torque [N m], torque_rate [N m/s]

franka:
  description: Franka Emika Panda, the manufacturer's joint limits (FCI documentation)
  robot: panda
  joints: 7
  limits:
    velocity: [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
    acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]
    jerk: [7500, 3750, 5000, 6250, 7500, 10000, 10000]
    torque: [87, 87, 87, 87, 12, 12, 12]
    torque_rate: 1000

# Franka Research 3, the FCI documentation's joint limits ("Robot and
# interface specifications", FR3; libfranka's rate_limiting.h for the FR3):
# velocity 2.62 rad/s (joints 1-4), 5.26, 4.18, 5.26 rad/s (5-7),
# acceleration 10 rad/s^2 and jerk 5000 rad/s^3 on every joint, torque
# 87 N m (1-4) and 12 N m (5-7), torque rate 1000 N m/s. Not modelled: the
# position-dependent velocity limits libfranka applies to the FR3,
# min(v_max, -offset + sqrt(2 decel (q_max - q))) (libfranka's
# joint_velocity_limits.cpp), below the figure above within 0.7 to 1.9 rad
# of a position limit, depending on the joint: a fast path keeps clear.
fr3:
  description: Franka Research 3, the manufacturer's joint limits (FCI documentation)
  robot: fr3
  joints: 7
  limits:
    velocity: [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26]
    acceleration: 10
    jerk: 5000
    torque: [87, 87, 87, 87, 12, 12, 12]
    torque_rate: 1000
