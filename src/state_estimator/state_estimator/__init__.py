"""State estimation: mocap/IMU error-state EKF and the moment-mismatch estimator (pure cores),
with thin rclpy nodes in ekf_node.py and moment_estimator_node.py (never imported here)."""
from .config import ConfigError
from .ekf import EkfConfig, EkfEstimate, EkfStats, InputRejected, MocapImuEkf
from .moment_estimator import (MomentEstimator, MomentEstimatorConfig, MomentSample,
                               offline_moment_estimate)

__all__ = ["ConfigError", "EkfConfig", "EkfEstimate", "EkfStats", "InputRejected", "MocapImuEkf",
           "MomentEstimator", "MomentEstimatorConfig", "MomentSample",
           "offline_moment_estimate"]
