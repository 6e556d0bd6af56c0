"""loadcarriage_ros: backpack load-carriage biomechanics (Ren, Jones & Howard 2005) for ROS 2 Jazzy.

Layers (imports point down only): cli -> ros -> viz -> io -> core.
`core` is pure numpy/scipy and never imports rclpy.
"""

__version__ = "0.1.0"

# The generated message code (loadcarriage_ros.msg) is installed by CMake into the ROS prefix
# (the venv's or a colcon workspace's site-packages/loadcarriage_ros/); the source tree holds no
# msg/ package. Extending __path__ lets `import loadcarriage_ros.msg` find it from the source tree.
from pkgutil import extend_path as _extend_path

__path__ = _extend_path(__path__, __name__)
del _extend_path
