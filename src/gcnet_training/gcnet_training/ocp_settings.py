"""Settings of the OCP that commands need without CasADi (for ``--help`` in the core install)."""
from __future__ import annotations

DEFAULT_N = 100  # Hermite-Simpson intervals of a dataset's trajectories
