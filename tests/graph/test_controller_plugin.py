"""A new controller is one package (issue 32): made from the documented template by
``flight-new-controller`` in a temp dir, installed there (pip --target: the venv and every file of
the stack untouched), found through its entry points and flown in the graph with the recorder;
the bring-up wires it from its declarations (it reads state/odom only: the EKF comes, the moment
estimator does not; its markers and commands are recorded, signed as its)."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flight_analysis.bag_reader import read_flight
from flight_bringup.launcher import run_scenario
from flight_bringup.new_controller import create
from flight_bringup.scenario import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parents[2]


def _tracked_state() -> str:
    """The checkout's tracked files as git sees them ('' where there is no git checkout)."""
    p = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True, text=True)
    return p.stdout if p.returncode == 0 else ""


def test_a_controller_made_from_the_template_flies_in_the_graph(tmp_path, monkeypatch):
    before = _tracked_state()
    pkg = create("hold_controller", tmp_path / "pkgs")
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--disable-pip-version-check", "--no-deps",
                    "--no-build-isolation", "--target", str(site), str(pkg)], check=True, capture_output=True)
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")])))
    monkeypatch.setenv("PATH", os.pathsep.join([str(site / "bin"), os.environ["PATH"]]))
    monkeypatch.syspath_prepend(str(site))

    s = load_scenario(pkg / "scenarios" / "hold_hover.yaml", {"duration": 3.0})
    assert s.nodes == ["plant", "ekf", "hold_controller"]       # wired from its declarations
    assert s.publishers()["rotor_cmd"] == "hold_controller"
    with pytest.raises(ScenarioError, match=r"controller\.targett: unknown key; did you mean 'target'"):
        load_scenario(pkg / "scenarios" / "hold_hover.yaml", {"controller": {"targett": [0, 0, -1]}})

    run = run_scenario(s, tmp_path, "plugin", progress=False)
    r = run.summary
    assert r["end"] == "duration" and not r["crashed"] and r["cmd_timeouts"] == 0 and r["failsafes"] == 0
    f = read_flight(run.bag)
    assert len(f.cmd.t) == r["timing"]["ticks"] == 1500          # every tick answered by the new node
    # from 0.5 m away (the scenario's start) it closes on the point it holds
    start = np.linalg.norm(f.truth.v[0, 0:3] - [0.0, 0.0, -1.5])
    end = np.linalg.norm(f.truth.v[-1, 0:3] - [0.0, 0.0, -1.5])
    assert start > 0.5 and end < 0.25, (start, end)
    assert f.counts.get("/flight/markers") == 1 and "/moment_ext" not in f.counts
    assert f.counts.get("/hold_controller/target") == 1          # a topic of its own type, recorded
    # the package's own test of its law (no ROS) passes as made
    t = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(pkg / "test")],
                       capture_output=True, text=True, cwd=tmp_path)
    assert t.returncode == 0, t.stdout[-2000:]
    assert _tracked_state() == before                            # no file of the stack changed
