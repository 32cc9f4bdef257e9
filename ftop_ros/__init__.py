"""ftop_ros: thin rclpy nodes around ftop_core."""
