"""The law alone (no ROS): from 0.5 m away it holds the target within 0.1 m after 5 s."""
import numpy as np

from example_controller.law import HoverLaw
from quad_model import hover_state, load_params
from quad_sim.plant import PlantCore


def test_holds_the_target():
    p = load_params()
    lim = p.limits("hover")
    core = PlantCore(p, lim, hover_state(p, np.array([0.5, -0.4, -1.2])), 0.001, 2)
    law = HoverLaw(p, lim, [0.0, 0.0, -1.5])
    for _ in range(2500):   # 5 s at 500 Hz
        w = law.command(core.x[:12])
        assert not core.step((w - lim.w_min) / (lim.w_max - lim.w_min))
    assert np.linalg.norm(core.x[0:3] - [0.0, 0.0, -1.5]) < 0.1
