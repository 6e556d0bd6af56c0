# Dependency keys package.xml may use, with where each was checked (test/test_package_meta.py
# holds package.xml to this list). rosdep resolves a key either from rosdistro's rosdep files
# or as a ROS package released into the distribution; a key in neither fails `rosdep install`.
#
# rosdep_keys: read in ros/rosdistro rosdep/python.yaml at commit
# 000730dc5f916eb05b15d3f183bd1c17bf1b4722 (the stored copy read with the project's search
# tools, 2026-12). Each key below is a top-level entry there. Checked ABSENT in the same file
# (alphabetical neighbours in brackets): python3-ezc3d-pip [python3-events-pip,
# python3-ezdxf], python3-mcap-pip and python3-mcap-ros2-support-pip [python3-matplotlib,
# python3-mechanize], python3-pyarrow [python3-py3exiv2-pip, python3-pyassimp],
# python3-rerun-sdk-pip [python3-requests-oauthlib, python3-retrying], python3-rosbags-pip
# [python3-rocker, python3-rosdep].
source_rosdep: "ros/rosdistro rosdep/python.yaml @ 000730dc5f916eb05b15d3f183bd1c17bf1b4722"
rosdep_keys:
  - python3-numpy
  - python3-scipy
  - python3-yaml
  - python3-matplotlib
  - python3-pytest
  - python3-hypothesis

# ROS 2 Jazzy packages (released into jazzy/distribution.yaml): the core packages the PyPI
# wheels also ship (ros2/rclpy, ros2/rcl_interfaces, ros2/common_interfaces, ros2/rosidl*,
# ament/ament_cmake), and pinocchio (ros2-gbp/pinocchio-release README: "pinocchio (jazzy)").
ros_packages:
  - ament_cmake
  - ament_cmake_python
  - rosidl_default_generators
  - rosidl_default_runtime
  - rclpy
  - rcl_interfaces
  - std_msgs
  - geometry_msgs
  - builtin_interfaces
  - diagnostic_msgs
  - rosgraph_msgs
  - visualization_msgs
  - tf2_msgs
  - pinocchio

# No rosdep key exists: installed with pip from requirements.txt (pinned), documented in
# package.xml and the README. import name -> pip distribution.
pip_only:
  ezc3d: ezc3d
  rosbags: rosbags
  mcap: mcap
  mcap_ros2: mcap-ros2-support
  rerun: rerun-sdk
  pyarrow: pyarrow
  dask: dask            # python3-dask not verified in rosdep/python.yaml: pip (requirements.txt)
  distributed: distributed
  # python3-numba IS a key in rosdep/python.yaml at the commit above, but it resolves on debian and
  # on ubuntu bionic/focal only (no noble entry, Jazzy's Ubuntu): as an <exec_depend> it would make
  # `rosdep install` fail on Jazzy. numba is optional (core/_jit.py runs the kernels as Python
  # without it): pip (requirements.txt).
  numba: numba
