"""Reality-gap axes: one definition for the ROS plant and the batch simulator."""
import numpy as np
import pytest

from flight_bringup.scenario import load_scenario
from quad_model import hover_command, hover_state, load_params
from quad_sim.disturbances import PlantConfigError, DisturbanceConfig
from quad_sim.gaps import AXES, BatchPlant
from quad_sim.plant import PlantCore
from quad_sim.config_check import checked_disturbances


@pytest.mark.parametrize("axis", [a for a in AXES if not AXES[a].estimator])
def test_every_gap_point_is_a_valid_scenario_and_a_batch_plant(axis):
    p = load_params()
    lim = p.limits("hover")
    a = AXES[axis]
    nominal = BatchPlant.from_overrides(a.overrides(a.nominal), p, lim)
    assert nominal.params == p and nominal.force_scale == 1.0 and not np.any(nominal.moment)
    assert nominal.u_max == 1.0 and nominal.cmd_delay_ticks == 0
    far = a.values[-1] if a.values[-1] != a.nominal else a.values[0]
    load_scenario("hover_point", a.overrides(far))          # the graph flies it as any scenario
    gap = BatchPlant.from_overrides(a.overrides(far), p, lim)
    changed = (gap.params != p, gap.force_scale != 1.0, bool(np.any(gap.moment)), gap.u_max != 1.0,
               gap.cmd_delay_ticks != 0)
    # each axis moves one thing, a pair (sag_kw, tau_delay) two
    assert sum(changed) == len(a.overrides(far)["disturbances"]), changed


def test_kw_and_mass_points_change_what_they_say():
    p = load_params()
    lim = p.limits("hover")
    assert BatchPlant.from_overrides(AXES["kw"].overrides(-20), p, lim).params.kw == pytest.approx(0.8 * p.kw)
    assert BatchPlant.from_overrides(AXES["mass"].overrides(40), p, lim).force_scale == pytest.approx(1 / 1.4)
    assert BatchPlant.from_overrides(AXES["battery_sag"].overrides(20), p, lim).u_max == pytest.approx(
        lim.to_u(0.8 * lim.w_max))


def test_plant_core_caps_commands_by_the_battery_and_delays_them():
    p = load_params()
    lim = p.limits("hover")
    x0 = hover_state(p, [0, 0, -1.5], 0.0)

    def rotors(dist, cmds):
        core = PlantCore(p, lim, x0, 1e-3, 2, dist)
        out = []
        for u in cmds:
            core.step(np.full(4, u))
            out.append(core.x[12])
        return np.array(out)

    cmds = [hover_command(p, lim)] * 5 + [1.0] * 40      # from trim: a repeated first command changes nothing
    free = rotors(DisturbanceConfig(), cmds)
    late = rotors(checked_disturbances({"cmd_delay_ticks": 2}), cmds)
    assert np.allclose(late[2:], free[:-2])                  # the same response, two ticks later
    capped = rotors(checked_disturbances({"battery_sag": 0.2}), [1.0] * 400)
    assert capped[-1] == pytest.approx(0.8 * lim.w_max, rel=1e-3)
    with pytest.raises(PlantConfigError, match="disturbances.battery_sag: input should be less than 1"):
        checked_disturbances({"battery_sag": 1.5})
    with pytest.raises(PlantConfigError, match="disturbances.cmd_delay_ticks: input should be a valid integer"):
        checked_disturbances({"cmd_delay_ticks": 1.5})


def test_a_sweep_resumes_reads_the_tolerated_range_and_flies_the_same_on_dask(tmp_path):
    """Two points of the roll-moment map of the nominal hover network (short flights) on two seed
    sets: it holds the target without the moment and loses it under 0.1 N m; run again, the sweep
    flies nothing; the sets pool into one rate with its interval, from which the tolerated range
    is read; and the same sweep on a 2-worker Dask LocalCluster gives the same figures."""
    from distributed import LocalCluster

    from flight_campaigns.robustness import sweep
    from flight_campaigns.robustness_points import pooled, tolerated

    lines = []
    kw = dict(n=3, values={"moment": [0.0, 0.1]}, window=1.0, seed_sets=2)
    pts = sweep(tmp_path / "local", ["hover_nominal"], ["moment"], progress=lines.append, **kw)
    assert [(p["value"], p["seed_set"]) for p in pts] == [(0.0, 0), (0.1, 0), (0.0, 1), (0.1, 1)] and len(lines) == 4
    assert pts[0]["success"] == 1.0 and pts[1]["success"] < 1.0
    assert sum(pts[1]["outcomes"].values()) == 3 and pts[0]["outcomes"]["success"] == 3
    both = pooled(pts)
    assert [(p["k"], p["n"]) for p in both] == [(6, 6), (pts[1]["k"] + pts[3]["k"], 6)]
    assert both[0]["interval"][0] == pytest.approx(0.6097, abs=1e-4)     # Wilson's lower end of 6/6
    assert tolerated(both, "hover_nominal", "moment", 0.9) is None        # 6 of 6 cannot show 90 %
    assert tolerated(both, "hover_nominal", "moment", 0.6) == (0.0, 0.0)
    again = []
    assert sweep(tmp_path / "local", ["hover_nominal"], ["moment"], progress=again.append, **kw) == pts
    assert again == ["4 of 4 points recorded earlier"]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = sweep(tmp_path / "dask", ["hover_nominal"], ["moment"], scheduler=cluster.scheduler_address,
                     progress=lambda _: None, **kw)
    strip = (lambda points: [{k: v for k, v in p.items() if k != "wall_s"} for p in points])
    assert strip(dask) == strip(pts)


def test_estimator_axes_change_the_graph_s_mocap_latency_and_noise():
    base = load_scenario("hover_point").raw
    late = load_scenario("hover_point", AXES["latency"].overrides(40)).raw
    assert late["mocap"]["latency"] == pytest.approx(0.04)
    loud = load_scenario("hover_point", AXES["noise"].overrides(3.0)).raw
    assert "noise_scale" not in loud                          # the record holds the noise flown
    for section, keys in (("sensors", ("accel_noise", "gyro_noise", "rotor_noise")),
                          ("mocap", ("position_noise", "attitude_noise_deg"))):
        for k in keys:
            assert loud[section][k] == pytest.approx(3.0 * base[section][k])
    assert loud["sensors"]["accel_bias"] == base["sensors"]["accel_bias"]   # biases are not noise
    with pytest.raises(Exception, match="noise_scale: input should be greater than or equal to 0"):
        load_scenario("hover_point", {"noise_scale": -1})
    with pytest.raises(ValueError, match="only disturbances act in the batch simulator"):
        BatchPlant.from_overrides(AXES["latency"].overrides(40), load_params(), load_params().limits("hover"))


def test_the_estimator_loop_flies_with_the_ekf_and_loses_it_past_the_apply_delay():
    """The graph's loop without ROS: with the default 10 ms mocap latency the hover network
    reaches its target from 0.3 m away; at 40 ms, beyond the EKF's 20 ms apply delay, every pose
    comes too late, the EKF never starts and the vehicle hovers on trim where it began."""
    from flight_campaigns.estimated_loop import fly_estimated
    from gcnet_controller.models import model_path
    from gcnet_controller.policy import GcnetPolicy
    from gcnet_training.evaluate import CRASH_RULES

    p = load_params()
    policy = GcnetPolicy.load(model_path("hover_nominal"))
    x0 = np.array([hover_state(p, [0.3, 0.0, 0.0], 0.0)] * 2)
    raws = [load_scenario("hover_point", AXES["latency"].overrides(v)).raw for v in (10, 40)]
    res = fly_estimated(policy, x0, raws, 2.5, CRASH_RULES)
    err = np.linalg.norm(res.truth[-1, :, 0:3], axis=1)
    assert not res.crashed.any()
    assert err[0] < 0.05 and res.energy[0] > 0
    assert err[1] == pytest.approx(0.3, abs=0.01) and res.energy[1] == 0.0


def test_spot_points_pick_the_safe_the_edge_points_and_the_first_past_the_range():
    from flight_campaigns.robustness_spot import spot_points

    pts = [{"controller": "c", "axis": "kw", "value": v, "success": s, "interval": [s - 0.01, s]}
           for v, s in ((-25, 0.2), (-20, 0.95), (-10, 1.0), (0, 1.0), (10, 1.0), (20, 0.5), (25, 0.0))]
    # the rate crosses 0.9 between -25 and -20 and between 10 and 20: all four are edge points
    assert spot_points(pts, "c", "kw") == [("safe", 0), ("edge", -25), ("edge", -20), ("edge", 10), ("edge", 20)]
    flat = [{**p, "success": 1.0, "interval": [0.99, 1.0]} for p in pts]
    # nothing crosses: the ends of the range instead
    assert spot_points(flat, "c", "kw") == [("safe", 0), ("edge", -25), ("edge", 25)]
    # a rate above the criterion whose interval reaches below it: an edge by its rate, past the range
    # by its interval
    loose = [{**p, "interval": [0.8, 1.0]} if p["value"] == 10 else p for p in pts]
    assert ("edge", 10) in spot_points(loose, "c", "kw")
    assert spot_points(pts, "c", "tau") == []                       # a map not swept


def test_the_fifth_claim_search_adds_each_gap_to_the_side_weight():
    from flight_campaigns.robustness_flights import _longest_run, side_weight, with_side_weight

    w = side_weight()["disturbances"]["side_weight"]
    both = with_side_weight("battery_sag", 10)["disturbances"]
    assert both["side_weight"] == w and both["battery_sag"] == pytest.approx(0.1)
    heavier = with_side_weight("mass", 20)["disturbances"]["side_weight"]
    assert heavier["moment"] == w["moment"]
    assert heavier["mass"] == pytest.approx(w["mass"] + 0.2 * load_params().mass)
    assert side_weight()["disturbances"]["side_weight"] == w               # the definition is not changed
    assert _longest_run(np.array([0, 1, 1, 0, 1, 1, 1, 0], bool)) == 3 and _longest_run(np.zeros(4, bool)) == 0
