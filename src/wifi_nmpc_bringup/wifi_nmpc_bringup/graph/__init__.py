"""The ROS graph: orchestration, node parameters, recorder node, replay."""
