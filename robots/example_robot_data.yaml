# Fixed-base arms of example-robot-data that trajscale knows by name, with the
# defaults they need. Any other fixed-base example-robot-data URDF arm loads
# by its name too; an entry here adds joints to lock, a default end-effector
# frame, and limits the URDF lacks. Every entry is loaded by the test suite.
#
#   locked_joints: {joint: position [m or rad]}   held fixed (grippers)
#   end_effector:  frame for Cartesian paths and replay traces
#   limits:        overrides, as in a config's robot.limits

panda:
  description: Franka Emika Panda, 7 joints (fingers locked)
  locked_joints: {panda_finger_joint1: 0.0, panda_finger_joint2: 0.0}
  end_effector: panda_hand_tcp

ur5:
  description: Universal Robots UR5, 6 joints
  end_effector: tool0

ur5_limited:
  description: Universal Robots UR5, 6 joints with +-pi position limits
  end_effector: tool0

ur3:
  description: Universal Robots UR3, 6 joints
  end_effector: tool0

ur10:
  description: Universal Robots UR10, 6 joints
  end_effector: tool0

xarm7:
  description: UFACTORY xArm 7, 7 joints
  end_effector: link_eef

z1:
  description: Unitree Z1, 6 joints (gripper locked)
  locked_joints: {jointGripper: 0.0}
  end_effector: gripperStator

double_pendulum:
  description: vertical double pendulum; its URDF has no limits, these are ours
  end_effector: link2
  limits:
    torque_limit: 5.0
    velocity_limit: 6.0
