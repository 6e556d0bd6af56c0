"""ROS 2 nodes: thin shells around loadcarriage_ros.core."""
