"""What a node executable does with what a user types: unknown parameters are refused, by name."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent


@pytest.mark.parametrize("exe, bad, valid", [("plant", "duraton", "duration"), ("recorder", "bag_path", "bag"),
                                             ("ekf_node", "mocap_delay", "mocap_apply_delay")])
def test_unknown_parameter_is_refused_with_the_valid_ones(tmp_path, exe, bad, valid, ros_domain):
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros_domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    r = subprocess.run([BIN / exe, "--ros-args", "-p", f"{bad}:=1"], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path, env=env)
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()[-1]
    assert f"unknown parameter(s) {bad}" in err and valid in err and "Traceback" not in r.stderr
    assert not any(tmp_path.iterdir())  # refused before doing anything (no bag directory)
