"""A SIGTERM to the process that flies a run (a sweep, a CI job, a shell's kill) stops the run's
graph as Ctrl-C does: no node process is left flying, and the bag is readable to its end."""
import signal
import subprocess
import sys
import time

from flight_analysis.bag_reader import read_flight


def test_a_sigterm_to_the_launcher_stops_its_graph_and_keeps_the_bag(tmp_path):
    code = ("from flight_bringup.launcher import run_scenario; "
            f"run_scenario('hover_point', {str(tmp_path)!r}, 'run', overrides={{'duration': 120.0}}, progress=False)")
    p = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 90
    while len(list((tmp_path / "run").glob("*.mcap"))) < 3:     # a few 1 s segments: the flight is on
        assert p.poll() is None and time.monotonic() < deadline, "the flight did not start"
        time.sleep(0.2)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode != 0 and "KeyboardInterrupt" in err
    time.sleep(0.5)
    left = subprocess.run(["pgrep", "-af", str(tmp_path)], capture_output=True, text=True).stdout
    assert left == "", f"processes of the run still up:\n{left}"
    fl = read_flight(tmp_path / "run", only={"truth"})
    assert len(fl.truth.t) > 500 and fl.truth.t[-1] < 120.0
