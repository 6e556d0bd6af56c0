"""Rerun logging and blueprint, shared by the Rerun node and the batch exporter. No rclpy."""
