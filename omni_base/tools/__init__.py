"""Tools a user runs without ROS: the simulator CLI, reports, calibration, the robot description,
recording and plotting (pure, no rclpy)."""
