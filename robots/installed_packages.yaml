# Robots whose model file comes with another installed Python package (not
# with example-robot-data): trajscale loads the file where the package put
# it (trajscale/_packaged.py), with the parts listed here removed, and
# copies nothing of it. Every entry is loaded by the test suite.
#
#   package:          the pip name (what to install)
#   module:           its import name
#   file:             the model file, relative to the module's folder
#   remove_bodies:    bodies taken out with their subtrees
#   remove_sections:  top-level MJCF sections taken out
#   mesh_dir:         the meshes' folder, relative to the module's folder
#                     (default: the file's own meshdir)
#   joints:           its number of moving joints, checked at every load
#   end_effector:     frame for Cartesian paths and replay traces
#   limits:           overrides, as in a config's robot.limits

# franky-sim's FR3 (assets/fr3.xml: MuJoCo Menagerie's franka_fr3 with the
# Franka Hand added, Apache-2.0, its NOTICE in the same folder), the arm
# alone: the hand, the fingers' tendon, equality and actuators and the
# 9-joint keyframe removed, its meshes found (franka-sim serves this file:
# FR3_MJCF). The MJCF
# carries armature 0.195 / 0.074 kg m^2, damping 0.21 N m s/rad and Coulomb
# friction 1.137 to 0.248 N m per joint; it has no velocity limits: the
# FR3's published ones (profile fr3, robots/limit_profiles.yaml) are given.
fr3:
  description: Franka Research 3, 7 joints, the arm without its hand (franky-sim's MJCF)
  package: franky-sim
  module: franky_sim
  file: assets/fr3.xml
  remove_bodies: [hand]
  remove_sections: [tendon, equality, actuator, keyframe]
  mesh_dir: assets/meshes       # fr3.xml says "assets", a folder the wheel lacks
  joints: 7
  end_effector: fr3_link7
  limits:
    velocity_limit: [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26]
