"""Flight metrics on synthetic flights with known answers."""
import numpy as np
import pytest

from flight_analysis.metrics import (energy_between, energy_curve, gate_passes, hover_legs, lap_times,
                                     saturation, tracking_error)

CORNERS = np.array([[-2.0, -1.5, -1.5], [2.0, -1.5, -1.5], [2.0, 1.5, -1.5], [-2.0, 1.5, -1.5]])


def _scripted_laps(n_laps=3, lap_time=4.0, dt=0.002):
    """A path along the rectangle at constant speed: each side takes lap_time / 4."""
    t = np.arange(0.0, n_laps * lap_time + dt / 2, dt)
    s = (t % lap_time) / (lap_time / 4)          # 0..4 along the sides
    k = np.minimum(s.astype(int), 3)
    frac = (s - k)[:, None]
    p = CORNERS[k] + frac * (CORNERS[(k + 1) % 4] - CORNERS[k])
    return t, p


def test_lap_times_of_a_scripted_path():
    t, p = _scripted_laps()
    passes = gate_passes(t, p, CORNERS, radius=0.5)
    assert [k for k, _, _ in passes] == [1, 2, 3, 0] * 3
    np.testing.assert_allclose(lap_times(passes), [4.0, 8.0, 12.0], atol=0.003)
    assert max(d for _, _, d in passes) < 0.01


def test_energy_of_a_constant_command():
    t = np.arange(0.0, 2.0001, 0.002)
    u = np.full((len(t), 4), 0.5)
    e = energy_curve(t, u)
    assert e[-1] == pytest.approx(2.0)            # 4 * 0.25 per second, for 2 s
    assert energy_between(t, u, 0.5, 1.5) == pytest.approx(1.0)
    np.testing.assert_allclose(saturation(np.array([[0.0, 1.0, 0.5, 0.2]] * 3)), [1, 1, 0, 0])


def test_hover_legs_arrival_overshoot_and_dive():
    """A scripted leg from (0,0,-1.5) to (4,0,-1.5): linear for 2 s, 0.2 m past, back, sagging 0.1 m."""
    t = np.arange(0.0, 4.0, 0.002)
    x = np.where(t < 2.0, 2.0 * t, np.where(t < 2.5, 4.0 + 0.4 * (t - 2.0), np.maximum(4.0, 4.2 - 0.4 * (t - 2.5))))
    z = -1.5 + 0.1 * np.sin(np.pi * np.clip(t / 2.0, 0, 1))
    p = np.stack([x, np.zeros_like(t), z], axis=1)
    u = np.full((len(t), 4), 0.5)
    sw = [(-1.0, np.array([0.0, 0.0, -1.5])), (0.0, np.array([4.0, 0.0, -1.5]))]
    (leg,) = hover_legs(t, p, t, u, sw, radius=0.1)
    assert leg.arrival == pytest.approx(1.95, abs=0.003)
    assert leg.overshoot == pytest.approx(0.2, abs=0.002)
    assert leg.dive == pytest.approx(0.1, abs=0.002)
    assert leg.energy == pytest.approx(1.95, abs=0.01)
    assert leg.final_error < 0.01


def test_tracking_error_of_an_offset_path():
    t = np.linspace(0, 1, 101)
    ref = np.stack([t, np.zeros_like(t), np.zeros_like(t)], axis=1)
    e = tracking_error(t, ref, t, ref + [0.0, 0.03, 0.04])
    assert e["rmse"] == pytest.approx(0.05) and e["max"] == pytest.approx(0.05)
