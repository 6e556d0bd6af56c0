"""Pure numpy/scipy biomechanics core: no rclpy, no file formats.

Every concern has a batch form (whole trial, arrays with a leading frame axis N) and a
streaming form (``step(...)`` one frame at a time) that run the same equations.
"""
