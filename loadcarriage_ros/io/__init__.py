"""File formats (TRC, MOT/STO, C3D, YAML marker maps, bags) -> core data types. No rclpy."""
