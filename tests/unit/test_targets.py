"""Target logic of the G&CNet: timed switching and gate frames."""
import math

import numpy as np
import pytest

from gcnet_controller.targets import TargetTracker

CORNERS = [[-2.0, -1.5, -1.5], [2.0, -1.5, -1.5], [2.0, 1.5, -1.5], [-2.0, 1.5, -1.5]]


def test_timed_switching_every_period():
    tr = TargetTracker(CORNERS, "timed", period=4.0)
    x = np.zeros(16)
    seen = []
    for t in np.arange(0.0, 33.0, 0.5):
        ch = tr.update(t, x)
        if ch.index is not None:
            seen.append((t, ch.index, ch.lap))
    assert [s[1] for s in seen] == [1, 2, 3, 0, 1, 2, 3, 0]
    assert [s[0] for s in seen] == [4.0, 8.0, 12.0, 16.0, 20.0, 24.0, 28.0, 32.0]
    assert seen[3][2] == 1 and seen[7][2] == 2


def test_hover_input_subtracts_target():
    tr = TargetTracker(CORNERS, "timed")
    x = np.arange(16, dtype=float)
    x[8] = 0.3
    inp = tr.network_input(x)
    np.testing.assert_allclose(inp[0:3], x[0:3] - np.array(CORNERS[0]))
    np.testing.assert_allclose(inp[3:], x[3:])


def test_gate_frames_follow_the_track():
    tr = TargetTracker(CORNERS, "gates", switch_radius=1.2)
    # the first gate is corners[0], approached from corners[3] along -y: frame yaw -90 deg
    assert tr.frame_yaw == pytest.approx(-math.pi / 2)
    tr.index = 1   # approached from corners[0] along +x
    assert tr.frame_yaw == pytest.approx(0.0)
    x = np.zeros(16)
    x[0:3] = [0.0, -1.5, -1.5]
    x[3:6] = [2.0, 0.0, 0.0]
    inp = tr.network_input(x)
    np.testing.assert_allclose(inp[0:3], [-2.0, 0.0, 0.0])   # 2 m before the gate on the approach
    tr.index = 2   # approached along +y: the frame turns by 90 deg
    x[0:3] = [2.0, -1.0, -1.5]
    x[3:6] = [0.0, 3.0, 0.0]
    x[8] = math.pi / 2 + 0.1
    inp = tr.network_input(x)
    np.testing.assert_allclose(inp[0:3], [-2.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(inp[3:6], [3.0, 0.0, 0.0], atol=1e-12)
    assert inp[8] == pytest.approx(0.1)


def test_gate_switch_within_radius_and_laps():
    tr = TargetTracker(CORNERS, "gates", switch_radius=1.2)
    x = np.zeros(16)
    laps = []
    for _lap in range(2):
        for k in range(4):
            x[0:3] = np.array(CORNERS[k]) + [0.5, 0.5, 0.0]
            ch = tr.update(0.0, x)
            assert ch.index == (k + 1) % 4
            if ch.lap is not None:
                laps.append(ch.lap)
    x[0:3] = np.array(CORNERS[0]) + [0.5, 0.5, 0.0]
    laps.append(tr.update(0.0, x).lap)   # back at the start gate: the second lap ends
    x[0:3] = [10.0, 10.0, 0.0]
    assert tr.update(0.0, x).index is None
    assert laps == [1, 2]


def test_bad_target_configs():
    with pytest.raises(ValueError, match="mode"):
        TargetTracker(CORNERS, "race")
    with pytest.raises(ValueError, match="two waypoints"):
        TargetTracker(CORNERS[:1], "gates")


def test_batch_targets_give_what_one_tracker_per_vehicle_gives_to_the_bit():
    """B vehicles wandering about the track (random walks through the gates' radii): the batch's
    switches, laps and network inputs equal those of one TargetTracker each, bit for bit."""
    from gcnet_controller.targets import BatchTargets

    rng = np.random.default_rng(3)
    B, steps = 24, 3000
    corners = np.array(CORNERS)
    trackers = [TargetTracker(corners, "gates", switch_radius=1.2) for _ in range(B)]
    batch = BatchTargets(corners, B, switch_radius=1.2)
    x = np.zeros((B, 16))
    x[:, 0:3] = corners[3] + rng.normal(scale=0.5, size=(B, 3))
    x[:, 3:6] = rng.normal(size=(B, 3))
    laps_seen = 0
    for k in range(steps):
        # each vehicle heads for its current gate with noise, so that it passes gates and laps
        goal = corners[batch.index]
        x[:, 0:3] += 0.02 * (goal - x[:, 0:3]) / np.linalg.norm(goal - x[:, 0:3], axis=1)[:, None] * 5
        x[:, 0:3] += rng.normal(scale=0.01, size=(B, 3))
        x[:, 3:6] = rng.normal(size=(B, 3))
        x[:, 6:9] = rng.uniform(-4, 4, size=(B, 3))
        x[:, 9:] = rng.normal(size=(B, 7))
        laps = batch.update(x)
        one = np.array([(lambda u: -1 if u.lap is None else u.lap)(tr.update(k * 0.002, x[b]))
                        for b, tr in enumerate(trackers)])
        np.testing.assert_array_equal(laps, one)
        np.testing.assert_array_equal(batch.index, [tr.index for tr in trackers])
        inp = batch.network_input(x)
        ref = np.stack([tr.network_input(x[b]) for b, tr in enumerate(trackers)])
        assert np.array_equal(inp, ref), k   # to the bit, not to a tolerance
        laps_seen += int((laps >= 1).sum())
    assert laps_seen > 0 and batch.passes.min() > 4
