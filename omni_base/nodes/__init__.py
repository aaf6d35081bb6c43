"""rclpy adapters: each module is one thin node around the pure core."""
