# The Panda of panda_franka.yaml, simulated as the arm you have rather than
# the URDF: the true arm has rotor inertia (armature), viscous and Coulomb
# friction and a 1 kg tool that the scaler's model does not know, and its
# sensors are noisy. The figures stand in for a real arm (there is no
# identified Panda here): armature and damping as MuJoCo Menagerie models
# the Panda (0.1 kg m^2, 1 N m s/rad), Coulomb friction of the order that
# dm-robotics-panda identifies (0.25 to 1.2 N m), a 1 kg payload 5 cm
# along the tool frame's z. What the scaler does not know, its disturbance
# estimate takes up; the commands sent still hold every Franka limit
# (acceleration, jerk and torque rate by differences at 1 kHz).
name: panda_real
description: Panda with its published limits, the true arm unlike the model (armature, friction, payload, noise).

robot:
  urdf: panda
  limits: franka                # velocity, acceleration, jerk, torque, torque rate

path:
  type: cartesian_line
  q_start: [0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.8]   # [rad]
  start: [0.45, -0.35, 0.35]    # [m], world frame
  end: [0.45, 0.35, 0.35]       # [m]
  orientation: fixed
  samples: 100

time_law:
  type: trapezoidal
  x_final: 0.7                  # [m]
  v_max: 10.0                   # [m/s]
  a_max: 100.0                  # [m/s^2]

controller:
  period: 1.0e-3                # [s]

simulation:
  duration: 1.5
  noise: {q: 1.0e-4, q_dot: 5.0e-3, distribution: gaussian, seed: 7}
  plant:                        # the true arm, unknown to the scaler
    armature: 0.1               # [kg m^2] per joint
    damping: 1.0                # [N m s/rad]
    friction: [0.8, 0.8, 0.8, 0.8, 0.5, 0.5, 0.3]   # [N m]
    payload: {mass: 1.0, com: [0.0, 0.0, 0.05]}     # [kg], [m] in the tool frame
