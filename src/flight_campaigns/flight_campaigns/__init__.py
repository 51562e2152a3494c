"""flight_campaigns: the campaigns flown over the runtime graph (flight_bringup): the paper's
experiments (``flight-experiment``), the fault matrix and soak (``flight-reliability``), the
robustness maps (``flight-robustness``) and the pre-registered verdict rules that judge them."""
from pathlib import Path

#: the campaigns' configuration files (experiments.yaml, reliability.yaml, verdicts.yaml)
CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
