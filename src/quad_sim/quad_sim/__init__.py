"""Simulated Bebop plant and mock OptiTrack: pure cores (plant.py, mocap.py) and thin nodes."""
