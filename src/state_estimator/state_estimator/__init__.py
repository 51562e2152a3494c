"""State estimation: mocap/IMU error-state EKF and the moment-mismatch estimator (pure cores),
with thin rclpy nodes in ekf_node.py and moment_estimator_node.py."""
from .config import ConfigError
from .ekf import EkfConfig, EkfEstimate, InputRejected, MocapImuEkf

__all__ = ["ConfigError", "EkfConfig", "EkfEstimate", "InputRejected", "MocapImuEkf"]
