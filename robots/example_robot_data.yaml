# Fixed-base arms of example-robot-data that trajscale knows by name, with the
# defaults they need. Any other fixed-base example-robot-data URDF arm loads
# by its name too; an entry here adds joints to lock, a default end-effector
# frame, and limits the URDF lacks or gets wrong. Every entry is loaded by the
# test suite and checked against the manufacturer's published figures
# (tests/test_robot.py: kinematics, joint count, limits).
#
#   model:         the URDF's robot name and
#   joints:        its number of moving joints, checked at every load
#   loader:        the example-robot-data loader class, where its own entry
#                  for the name loads another robot
#   locked_joints: {joint: position [m or rad]}   held fixed (grippers)
#   end_effector:  frame for Cartesian paths and replay traces
#   limits:        overrides, as in a config's robot.limits

panda:
  description: Franka Emika Panda, 7 joints (fingers locked)
  model: panda
  joints: 7
  locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
  end_effector: panda_hand_tcp

# The UR URDFs of example-robot-data round the joint speeds of the user
# manuals (CB3: 180 deg/s, the UR3's wrists 360 deg/s, the UR10's base and
# shoulder 120 deg/s) to 3.15, 3.2 and 2.16 rad/s, and give the UR10's wrists
# 54 N m for 56: the published figures are used.
ur5:
  description: Universal Robots UR5, 6 joints
  model: ur5
  joints: 6
  end_effector: tool0
  limits:
    velocity_limit: 3.141592653589793

ur5_limited:
  description: Universal Robots UR5, 6 joints with +-pi position limits
  model: ur5
  joints: 6
  end_effector: tool0
  limits:
    velocity_limit: 3.141592653589793

# example-robot-data's `ur3` loads the UR5's URDF (its UR3 loader is not the
# one registered under the name), and its UR3 URDF carries the UR10's limits:
# the UR3 loader, with the UR3's published torques and speeds.
ur3:
  description: Universal Robots UR3, 6 joints
  model: ur3
  joints: 6
  loader: UR3Loader
  end_effector: tool0
  limits:
    torque_limit: [56, 56, 28, 12, 12, 12]
    velocity_limit: [3.141592653589793, 3.141592653589793, 3.141592653589793,
                     6.283185307179586, 6.283185307179586, 6.283185307179586]

ur10:
  description: Universal Robots UR10, 6 joints
  model: ur10
  joints: 6
  end_effector: tool0
  limits:
    torque_limit: [330, 330, 150, 56, 56, 56]
    velocity_limit: [2.0943951023931953, 2.0943951023931953, 3.141592653589793,
                     3.141592653589793, 3.141592653589793, 3.141592653589793]

# The xArm URDF rounds the published 180 deg/s to 3.14 rad/s.
xarm7:
  description: UFACTORY xArm 7, 7 joints
  model: UF_ROBOT
  joints: 7
  end_effector: link_eef
  limits:
    velocity_limit: 3.141592653589793

z1:
  description: Unitree Z1, 6 joints (gripper locked)
  model: z1_description
  joints: 6
  locked_joints: {jointGripper: 0.0}
  end_effector: gripperStator

double_pendulum:
  description: vertical double pendulum; its URDF has no limits, these are ours
  model: 2dof_planar
  joints: 2
  end_effector: link2
  limits:
    torque_limit: 5.0
    velocity_limit: 6.0
