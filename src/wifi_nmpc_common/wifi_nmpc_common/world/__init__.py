"""The world both the plant and the controller see: reference, obstacles, unicycle dynamics.

Pure Python and numpy (no rclpy): ``dynamics`` (exact arcs), ``reference`` (the
lemniscate), ``world`` (WorldConfig, World, Obstacle).
"""
