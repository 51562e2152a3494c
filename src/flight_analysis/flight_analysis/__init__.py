"""Recorded flights, offline: bags (the crash-safe writer, reading, export, repair), metrics, plots, reports (no rclpy)."""
