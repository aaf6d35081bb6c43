"""The simulation stack: plants, the closed loop, scenarios and batch runs (pure, no rclpy)."""
