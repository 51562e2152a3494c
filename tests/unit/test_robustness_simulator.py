"""The robustness sweep's batch flights fly the compiled batch simulator unless told otherwise,
and give the numpy loop's figures."""
import pytest

from flight_campaigns.robustness_flights import fly_points, simulator


def test_sweep_flights_fly_compiled_by_default_with_numpy_s_figures(monkeypatch):
    monkeypatch.delenv("FLIGHT_BATCH_SIM", raising=False)
    assert simulator() == "auto"
    keys = [("moment", 0.02)]        # one vehicle: the numpy loop costs ~1 ms a step at B = 4
    figs = {}
    for backend in ("numpy", "compiled"):
        monkeypatch.setenv("FLIGHT_BATCH_SIM", backend)
        assert simulator() == backend
        figs[backend] = [{k: v for k, v in p.items() if k != "wall_s"} for p in fly_points("hover_nominal", keys, 1, 0.5)]
    assert figs["numpy"] == figs["compiled"]
    assert figs["numpy"][0]["crashes"] == 0
    monkeypatch.setenv("FLIGHT_BATCH_SIM", "gpu")
    with pytest.raises(ValueError, match="unknown batch simulator backend 'gpu'"):
        fly_points("hover_nominal", keys, 1, 0.5)
