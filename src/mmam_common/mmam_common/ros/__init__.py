"""The ROS runtime of every node and tool: node_main, shutdown, qos, topics, executors, ... (rclpy)."""
