"""
ROS 2 nodes: thin shells that translate messages and parameters into core calls.

Only this package (and the driver's ROS glue) imports rclpy.  Each
``<name>_node`` module exposes ``main(args=None) -> int``, the console script
installed to ``lib/pma_epsmc/<name>``.
"""
