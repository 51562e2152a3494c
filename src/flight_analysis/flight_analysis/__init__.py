"""Offline analysis of recorded flights: bag reading, metrics, plots, reports (no rclpy)."""
