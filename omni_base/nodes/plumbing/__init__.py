"""What the nodes and ROS tools share: message conversions, parameter tables, QoS, the runtime,
log throttling, the params-file reader and the graph check."""
