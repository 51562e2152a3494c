"""DFBC baseline of SPEC section 5: minimum-snap planner and cascaded INDI tracker (pure, no rclpy)."""
