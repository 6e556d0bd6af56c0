<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>loadcarriage_ros</name>
  <version>0.1.0</version>
  <description>
    Load-carriage biomechanics for ROS 2 Jazzy after Ren, Jones and Howard (2005): 13-segment
    sagittal whole-body inverse dynamics driven by kinematics, a backpack sliding along the trunk on
    a nonlinear spring-damper suspension, and mechanical energy expenditure per gait cycle.
    Custom messages for segment kinematics, pack state, strap forces, ground reactions, joint loads,
    gait events and per-cycle energetics.
  </description>
  <maintainer email="maintainers@loadcarriage.org">loadcarriage_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>ament_cmake_python</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>builtin_interfaces</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- pip-only (no rosdep key in rosdistro, see docs/rosdep_keys.yaml): ezc3d, rosbags, mcap,
       mcap-ros2-support, rerun-sdk, pyarrow, dask, distributed; numba (optional, compiles the per-frame kernels;
       python3-numba has no noble key). Install them with
       `pip install -r requirements.txt` (pinned) before `colcon build`. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>pinocchio</test_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
