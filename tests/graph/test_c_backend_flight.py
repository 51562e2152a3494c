"""The G&CNet node's two backends fly the same flight: `backend: c` (the model's C export,
compiled) and `backend: onnx` (onnxruntime), composed, lockstep, read back from the bags."""
import numpy as np
import pytest

from flight_analysis.bag_reader import read_flight
from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario
from gcnet_controller.policy import c_compiler_available
from quad_model.units import rad_s_to_rpm


@pytest.mark.skipif(not c_compiler_available(), reason="no C compiler: the C backend cannot be built")
def test_c_and_onnx_backends_command_the_same_rotor_speeds(tmp_path):
    s = load_scenario("hover_point", {"duration": 2.0})
    runs = {b: run_scenario(s, tmp_path, b, progress=False, param_overrides={"gcnet_controller": {"backend": b}})
            for b in ("onnx", "c")}
    logs = {b: (tmp_path / f"{b}.run" / "container.log").read_text() for b in runs}
    assert "on onnxruntime," in logs["onnx"]
    assert "on C (gcnet_hover_nominal_" in logs["c"] and "probe states" in logs["c"]
    f = {b: read_flight(r.bag) for b, r in runs.items()}
    for b, r in runs.items():
        assert r.summary["end"] == "duration" and not r.summary["crashed"], b
        assert r.summary["cmd_timeouts"] == 0 and r.summary["failsafes"] == 0, b
    a, c = f["onnx"].cmd, f["c"].cmd
    assert len(a) == len(c) >= 990                       # 1000 ticks, the first few at trim
    np.testing.assert_array_equal(a.t, c.t)
    diff = np.abs(rad_s_to_rpm(a.v) - rad_s_to_rpm(c.v))
    assert diff.max() <= 1e-3, f"rotor_cmd differs by up to {diff.max():.2e} rpm"
    assert np.ptp(rad_s_to_rpm(c.v)) > 50.0              # the network commanded, not a constant trim
