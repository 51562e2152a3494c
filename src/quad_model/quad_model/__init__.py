"""Pure quadrotor model: vehicle parameters, dynamics, frames, integrators, batch simulator (no rclpy)."""
from .batch_sim import BatchResult, BatchSimulator, Disturbance
from .crash import CrashRules
from .dynamics import model_moments, specific_force, state_derivative
from .params import ParameterError, RotorLimits, VehicleParams, load_params, vehicle_names
from .trim import hover_command, hover_rpm, hover_state

__all__ = ["BatchResult", "BatchSimulator", "Disturbance", "CrashRules", "model_moments",
           "specific_force", "state_derivative", "VehicleParams", "ParameterError", "RotorLimits",
           "load_params", "vehicle_names", "hover_command", "hover_rpm", "hover_state"]
