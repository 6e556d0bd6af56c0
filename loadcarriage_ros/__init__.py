"""loadcarriage_ros: backpack load-carriage biomechanics (Ren, Jones & Howard 2005) for ROS 2 Jazzy.

Layers (imports point down only): cli -> ros -> viz -> io -> core.
`core` is pure numpy/scipy and never imports rclpy.
"""

__version__ = "0.1.0"
