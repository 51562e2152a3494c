"""The scenario contract: one typed schema refuses every bad scenario before any process starts,
in one line naming the file, the key path and the value; the plant's defaults come from it; the
users' page of scenario keys is made from it."""
from __future__ import annotations

from pathlib import Path

import pytest

from flight_bringup import cli
from flight_bringup.scenario import ScenarioError, load_scenario

GOOD = "duration: 2.0\ncontroller: {type: gcnet, model: hover_nominal, targets: [[0, 0, -1.5]]}\n"
DFBC = "controller: {type: dfbc, laps_flown: 1}\n"
WAYPOINT = "rotor_limits: waypoint\ncontroller: {type: gcnet, model: waypoint_adaptive, mode: gates, targets: track}\n"

#: (scenario text, words the one-line error must hold besides the file name); every section is here
BAD = [
    # top level
    (GOOD + "durration: 3\n", ["durration: unknown key; did you mean 'duration'?"]),
    (GOOD.replace("2.0", "1.0e+9"), ["duration: input should be less than or equal to 3600, got 1000000000.0"]),
    # YAML 1.1 (PyYAML) reads 1e9 as text: refused, not flown as a string
    (GOOD.replace("2.0", "1e9"), ["duration: input should be a valid number, got '1e9'"]),
    (GOOD.replace("2.0", ".nan"), ["duration: input should be a finite number, got nan"]),
    (GOOD.replace("2.0", "-1"), ["duration: input should be greater than 0"]),
    (GOOD + "lockstep: 'false'\n", ["lockstep: input should be a valid boolean, got 'false'"]),
    (GOOD + "seed: 1.5\n", ["seed: input should be a valid integer"]),
    (GOOD + "seed: true\n", ["seed: input should be a valid integer, got True"]),
    (GOOD + "rotor_limits: fast\n", ["rotor_limits: input should be 'hover' or 'waypoint'"]),
    (GOOD + "vehicle: bebp\n", ["vehicle: not a shipped vehicle; did you mean 'bebop'? (shipped: bebop, crazyflie), "
                                "got 'bebp'"]),
    (GOOD + "vehicle: crazyflie\n", ["controller.model: model hover_nominal.onnx was made for vehicle bebop "
                                     "(hash unknown), this flight flies crazyflie (hash "]),
    (GOOD + "physics_rate: 750\n", ["physics_rate: must be an integer multiple of control_rate (500 Hz)"]),
    (GOOD + "control_rate: .inf\n", ["control_rate: input should be a finite number"]),
    (GOOD + "cmd_timeout: 0\n", ["cmd_timeout: input should be greater than 0"]),
    (GOOD + "compose: together\n", ["compose: input should be 'all', 'chain' or 'separate'"]),
    (GOOD + "noise_scale: -2\n", ["noise_scale: input should be greater than or equal to 0"]),
    (GOOD + "base: nothing\n", ["base: no base file"]),
    ("duration: [1\n", ["malformed YAML"]),
    ("- 1\n- 2\n", ["(top level): must be a mapping"]),
    # start, crash
    (GOOD + "start: {positon: [0, 0, -1]}\n", ["start.positon: unknown key; did you mean 'position'?"]),
    (GOOD + "start: {position: [0, 0]}\n", ["start.position: list should have at least 3 items"]),
    (GOOD + "start: {yaw: '0'}\n", ["start.yaw: input should be a valid number, got '0'"]),
    (GOOD + "crash: {ground: 0}\n", ["crash.ground: unknown key; did you mean 'ground_z'?"]),
    (GOOD + "crash: {arena_half_size: -5}\n", ["crash.arena_half_size: input should be greater than 0"]),
    # disturbances
    (GOOD + "disturbances: {constant_moment: [1, 2]}\n", ["disturbances.constant_moment: list should have at least 3"]),
    (GOOD + "disturbances: {side_weight: {mas: 0.04}}\n", ["disturbances.side_weight.mas: unknown key; did you mean 'mass'?"]),
    (GOOD + "disturbances: {side_weight: {mass: -0.1}}\n", ["disturbances.side_weight.mass: input should be greater than or equal to 0"]),
    (GOOD + "disturbances: {forward_pitch: {cutoff_hz: 0}}\n", ["disturbances.forward_pitch.cutoff_hz: input should be greater than 0"]),
    (GOOD + "disturbances: {model_scale: {kww: 1.1}}\n", ["disturbances.model_scale: 'kww' is not a scalable", "did you mean 'kw'?"]),
    (GOOD + "disturbances: {battery_sag: 1.0}\n", ["disturbances.battery_sag: input should be less than 1"]),
    (GOOD + "disturbances: {cmd_delay_ticks: 1.5}\n", ["disturbances.cmd_delay_ticks: input should be a valid integer"]),
    (GOOD + "disturbances: {constant_moment: [5, 0, 0]}\n", ["disturbances.constant_moment: moments must lie within +-1 N m"]),
    # sensors, mocap
    (GOOD + "sensors: {acel_noise: 0.1}\n", ["sensors.acel_noise: unknown key; did you mean 'accel_noise'?"]),
    (GOOD + "sensors: {gyro_noise: -0.1}\n", ["sensors.gyro_noise: input should be greater than or equal to 0"]),
    (GOOD + "sensors: {accel_bias: [0, 0, .nan]}\n", ["sensors.accel_bias[2]: input should be a finite number"]),
    (GOOD + "mocap: {rate: fast}\n", ["mocap.rate: input should be a valid number, got 'fast'"]),
    (GOOD + "mocap: {inline: 'yes'}\n", ["mocap.inline: input should be a valid boolean, got 'yes'"]),
    (GOOD + "mocap: {dropouts: [[2.0, 1.0]]}\n", ["mocap.dropouts: window 0: the end must come after the start"]),
    (GOOD + "mocap: {drop_probability: 2}\n", ["mocap.drop_probability: input should be less than or equal to 1"]),
    # estimator
    (GOOD + "estimator: {ekf: {mocap_apply_dealy: 0.03}}\n", ["estimator.ekf.mocap_apply_dealy: not a parameter of ekf; did you mean 'mocap_apply_delay'?"]),
    (GOOD + "estimator: {ekf: {compensate_latency: 'false'}}\n", ["estimator.ekf.compensate_latency: must be true or false, got 'false'"]),
    (GOOD + "estimator: {ekf: {mocap_apply_delay: 0.5}}\n", ["estimator.ekf:", "history_duration"]),
    (GOOD + "estimator: {moment: {cutoff_hz: .nan}}\n", ["estimator.moment.cutoff_hz: must be a finite number"]),
    (GOOD + "estimator: {ukf: {}}\n", ["estimator.ukf: unknown key; did you mean 'ekf'?"]),
    # controller
    ("duration: 2.0\n", ["controller: required key missing"]),
    (GOOD.replace("gcnet", "pid"), ["controller.type: must be one of ['dfbc', 'gcnet'], got 'pid'"]),
    (GOOD.replace("model: hover_nominal", "modle: hover_nominal"), ["controller.modle: unknown key; did you mean 'model'?"]),
    (GOOD + "controller: {type: gcnet, model: hover_nominal, targets: [[0, 0, -1.5]], swich_period: 3}\n",
     ["controller.swich_period: unknown key; did you mean 'switch_period'?"]),
    ("controller: {type: gcnet, model: hover_nominal, targets: [[0, 0, .nan]]}\n", ["controller.targets[0][2]: input should be a finite number"]),
    ("controller: {type: gcnet, model: hover_nominal, targets: [[0, 0, up]]}\n", ["controller.targets[0][2]: input should be a valid number, got 'up'"]),
    ("controller: {type: gcnet, model: hover_nominal}\n", ["controller.targets: required key missing"]),
    (GOOD.replace("hover_nominal", "no_such_model"), ["controller.model:", "no_such_model"]),
    (GOOD.replace("hover_nominal", "/tmp/missing.onnx"), ["controller.model:", "missing.onnx"]),
    (GOOD.replace("hover_nominal", "waypoint_adaptive"), ["controller.model: model waypoint_adaptive commands 3000..12000 rpm"]),
    (GOOD.replace("targets", "mode: gates, targets"), ["controller.mode: model hover_nominal is a hover model"]),
    (GOOD + "controller: {type: gcnet, model: hover_nominal, targets: [[0, 0, -1.5]], params: {switch_radus: 1}}\n",
     ["controller.params.switch_radus: not a parameter of gcnet_controller; did you mean 'switch_radius'?"]),
    (DFBC + "controller: {type: dfbc, params: {alpha: '1.1'}}\n", ["controller.params.alpha: must be a finite number, got '1.1'"]),
    (DFBC + "controller: {type: dfbc, params: {alpha: -1.0}}\n", ["controller.params.alpha: must be positive"]),
    (DFBC + "controller: {type: dfbc, laps_flown: 0}\n", ["controller.laps_flown: input should be greater than or equal to 1"]),
    (DFBC + "controller: {type: dfbc, laps: 2}\n", ["controller.laps: unknown key; did you mean 'laps_flown'?"]),
    # record, track, faults, on_death
    (GOOD + "record: {segment_secs: 1}\n", ["record.segment_secs: unknown key; did you mean 'segment_seconds'?"]),
    (GOOD + "record: {storage: rosbag}\n", ["record.storage: input should be 'mcap' or 'sqlite3'"]),
    (WAYPOINT + "track_offset: [[0, 0]]\n", ["track_offset[0]: list should have at least 3 items"]),
    (GOOD + "faults: [{kind: kill, node: ekf, at: 5.0}]\n", ["faults[0].at: must lie in the flight"]),
    (GOOD + "faults: [{kind: explode, at: 1.0}]\n", ["faults[0].kind: must be one of"]),
    (GOOD + "on_death: {ekf: restart}\n", ["on_death.ekf: must be one of"]),
]


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad scenario.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, words", BAD, ids=[f"{i:02d}" for i in range(len(BAD))])
def test_a_bad_scenario_is_refused_before_start_in_one_line_naming_file_and_key(tmp_path, capsys, text, words):
    path = _write(tmp_path, text)
    out = tmp_path / "bags"
    rc = cli.main([str(path), "--out", str(out), "--name", "run"])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert len(err.splitlines()) == 1, err          # one line, no traceback
    assert str(path) in err
    for w in words:
        assert w in err
    assert not out.exists()                          # nothing started, no bag folder


def test_the_table_covers_every_section_of_the_schema():
    from flight_bringup.scenario import ScenarioModel

    tried = {t.split(":")[0].split(".")[0].split("[")[0] for _, ws in BAD for t in ws}
    missing = set(ScenarioModel.model_fields) - tried - {"name", "description"}
    assert not missing, f"no bad case for {sorted(missing)}"
    assert len(BAD) >= 25


def test_good_scenarios_keep_their_values_and_take_the_schemas_defaults(tmp_path):
    s = load_scenario(_write(tmp_path, GOOD + "controller: {type: gcnet, model: hover_nominal, targets: [[1, 2, -1]], "
                                              "switch_period: 3}\nstart: {position: [0, 1, -2]}\n"))
    p = s.node_parameters()
    assert p["gcnet_controller"]["switch_period"] == 3.0 and s.start_position == [0.0, 1.0, -2.0]
    assert p["plant"]["initial_position"] == [0.0, 1.0, -2.0]
    assert isinstance(p["plant"]["duration"], float) and p["plant"]["lockstep"] is True
    # without a start position the flight starts at its first waypoint
    assert load_scenario(_write(tmp_path, GOOD)).start_position == [0.0, 0.0, -1.5]
    # the shipped scenarios all load
    for name in ("hover_point", "hover_square", "hover_square_adaptive_roll", "track_gcnet", "track_dfbc"):
        load_scenario(name)


def test_the_plant_node_declares_the_schemas_defaults():
    """One source of every default: the plant's parameters are the schema's values, so that a
    ``ros2 run quad_sim plant`` and a scenario that leaves a key out fly the same plant."""
    from quad_sim.plant_node import PlantNode
    from quad_sim.sections import PlantSettings

    table = {k: p.default for k, p in PlantNode.PARAMETERS.items()}
    d = PlantSettings()
    expect = {"duration": d.duration, "seed": d.seed, "control_rate": d.control_rate, "physics_rate": d.physics_rate,
              "lockstep": d.lockstep, "cmd_timeout": d.cmd_timeout, "rotor_limits": d.rotor_limits,
              "initial_yaw": d.start.yaw, "mocap_inline": d.mocap.inline,
              "disturbances.forward_pitch_cutoff_hz": d.disturbances.forward_pitch.cutoff_hz,
              "disturbances.side_weight_mass": d.disturbances.side_weight.mass,
              "crash.ground_z": d.crash.ground_z, "crash.arena_half_size": d.crash.arena_half_size,
              **{f"sensors.{k}": v for k, v in d.sensors.model_dump().items()},
              **{f"mocap.{k}": v for k, v in d.mocap.model_dump(exclude={"inline", "dropouts"}).items()}}
    for key, value in expect.items():
        assert table[key] == value and type(table[key]) is type(value), key


def test_the_scenario_keys_page_is_made_from_the_schema():
    from flight_bringup.scenario_docs import render

    page = Path(__file__).resolve().parents[2] / "docs" / "scenario_keys.md"
    assert page.read_text() == render(), \
        "docs/scenario_keys.md is stale: python -m flight_bringup.scenario_docs docs/scenario_keys.md"


def test_overrides_are_checked_like_the_file(tmp_path):
    with pytest.raises(ScenarioError, match="lockstep: input should be a valid boolean, got 'no'"):
        load_scenario("hover_point", {"lockstep": "no"})
    assert cli.main(["hover_point", "--set", "duration=1e9", "--out", str(tmp_path / "o")]) != 0
    assert not (tmp_path / "o").exists()


#: (loader, file text, words the one-line error must hold besides the file name)
BAD_FILES = [
    ("experiments", "experiments: {x: {flights: {a: {scenario: hover_point, set: {disturbances: {battery_sgag: 0.1}}}}}}\n",
     ["experiments.x.flights.a:", "disturbances.battery_sgag: unknown key; did you mean 'battery_sag'?"]),
    ("experiments", "experiments: {x: {flights: {a: {scenario: track_dfbc, sweep: {param: alpha, start: 1.0, step: 0, "
                    "max: 2}}}}}\n", ["experiments.x.flights.a.sweep.step: input should be greater than 0"]),
    ("experiments", "experiments: {x: {flights: {a: {scenario: track_dfbc, sweep: {param: alpah, start: 1.0, step: 0.1, "
                    "max: 1.2}}}}}\n",
     ["experiments.x.flights.a_alpah_1.00:", "controller.params.alpah: not a parameter of dfbc_indi; did you mean 'alpha'?"]),
    ("experiments", "experiments: {x: {descripton: y, flights: {a: {scenario: hover_point}}}}\n",
     ["experiments.x.descripton: unknown key; did you mean 'description'?"]),
    ("experiments", "experiments: {}\n", ["experiments: dictionary should have at least 1 item"]),
    ("reliability", "cases: {a: {scenario: hover_point, expect: recovr}}\nsoak: {scenario: hover_point, duration: 10.0}\n",
     ["cases.a.expect: input should be 'recover', 'end', 'continue' or 'unchanged'"]),
    ("reliability", "cases: {a: {scenario: hover_point, expect: unchanged, compare: b}}\n"
                    "soak: {scenario: hover_point, duration: 10.0}\n", ["cases.a.compare: must name another case, got 'b'"]),
    ("reliability", "cases: {a: {scenario: hover_point, expect: recover}}\nsoak: {scenario: hover_point}\n",
     ["soak.duration: required key missing"]),
    ("reliability", "cases: {a: {scenario: hover_point, expect: recover, set: {faults: [{kind: drop, topic: imu, at: 9.0, "
                    "duration: 1}]}}}\nsoak: {scenario: hover_point, duration: 10.0}\n",
     ["cases.a:", "faults[0].at: must lie in the flight"]),
]


@pytest.mark.parametrize("loader, text, words", BAD_FILES, ids=[f"{b[0]}-{i}" for i, b in enumerate(BAD_FILES)])
def test_a_bad_experiments_or_reliability_file_is_refused_in_one_line(tmp_path, loader, text, words):
    from flight_campaigns.experiments import load_experiments
    from flight_campaigns.reliability import load_matrix

    path = tmp_path / f"{loader}.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        {"experiments": load_experiments, "reliability": load_matrix}[loader](path)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg
    for w in words:
        assert w in msg


def test_node_processes_load_no_schema_and_a_hand_started_plant_checks_its_parameters(ros_domain):
    """The launcher hands nodes checked parameters (``schema_checked``), so their processes spend no
    start-up on pydantic; a plant started by hand checks its own, in one line naming the key."""
    import os
    import subprocess
    import sys

    code = ("import sys, flight_ros.container, quad_sim.plant_node, quad_sim.mocap_node, state_estimator.ekf_node, "
            "state_estimator.moment_estimator_node, gcnet_controller.node, dfbc_indi.node, "
            "flight_bringup.recorder_node; print('pydantic' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "False"
    exe = Path(sys.executable).parent / "plant"
    p = subprocess.run([str(exe), "--ros-args", "-p", "disturbances.battery_sag:=1.5"], capture_output=True, text=True,
                       env={**os.environ, "ROS_DOMAIN_ID": str(ros_domain)}, timeout=60)
    err = p.stderr.strip()
    assert p.returncode == 2 and len(err.splitlines()) == 1, err
    assert "disturbances.battery_sag: input should be less than 1, got 1.5" in err
