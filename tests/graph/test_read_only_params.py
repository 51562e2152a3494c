"""Parameters are read at start: a set_parameters call on a running node is refused, in words that
name the node and the parameter, and changes nothing; in a flight_container a -p without a node
name goes to every node, and -p node:name:=value to that node only (docs/nodes.md)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python

BIN = Path(sys.executable).parent
NODES = "ekf,moment_estimator"
RCLPY_OWN = {"use_sim_time", "start_type_description_service"}


def _env(domain: int) -> dict[str, str]:
    return {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


class Caller:
    """A plain rclpy node of its own context that calls other nodes' parameter services."""

    def __init__(self, domain: int):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("param_caller", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self._clients = {}

    def call(self, srv_type, service: str, request, proc: subprocess.Popen):
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(srv_type, service)
            # the container's nodes come up within seconds; give a loaded machine more
            while not client.wait_for_service(timeout_sec=1.0):
                assert proc.poll() is None, f"the container ended: {proc.communicate()[1]}"
        fut = client.call_async(request)
        self.ex.spin_until_future_complete(fut, timeout_sec=30.0)
        assert fut.done(), f"no answer from {service}"
        return fut.result()

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def container(tmp_path, ros_domain, monkeypatch):
    """flight_container with ekf and moment_estimator, moment_estimator's cutoff_hz given to it alone."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    proc = subprocess.Popen([BIN / "flight_container", "--nodes", NODES, "--ros-args",
                             "-p", "moment_estimator:cutoff_hz:=5.0"],
                            cwd=tmp_path, env=_env(ros_domain), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    caller = Caller(ros_domain)
    try:
        yield proc, caller
    finally:
        caller.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        proc.communicate()


def _values(caller, proc, node: str, names: list[str]) -> dict:
    r = caller.call(GetParameters, f"/{node}/get_parameters", GetParameters.Request(names=names), proc)
    return {n: parameter_value_to_python(v) for n, v in zip(names, r.values)}


def test_a_running_node_refuses_to_set_what_it_read_at_start(container):
    proc, caller = container
    me = "moment_estimator"
    # -p moment_estimator:cutoff_hz:=5.0 reached moment_estimator (and not ekf, which would have refused it)
    assert _values(caller, proc, me, ["cutoff_hz"]) == {"cutoff_hz": 5.0}

    r = caller.call(SetParameters, f"/{me}/set_parameters",
                    SetParameters.Request(parameters=[Parameter("cutoff_hz", value=3.0).to_parameter_msg()]), proc)
    assert [(x.successful, x.reason) for x in r.results] == [
        (False, "moment_estimator: parameter cutoff_hz cannot change in flight (read at start)")]
    r = caller.call(SetParametersAtomically, f"/{me}/set_parameters_atomically", SetParametersAtomically.Request(
        parameters=[Parameter("cutoff_hz", value=3.0).to_parameter_msg(),
                    Parameter("rate_hz", value=250.0).to_parameter_msg()]), proc)
    assert not r.result.successful
    assert r.result.reason == "moment_estimator: parameters cutoff_hz, rate_hz cannot change in flight (read at start)"
    assert _values(caller, proc, me, ["cutoff_hz", "rate_hz"]) == {"cutoff_hz": 5.0, "rate_hz": 500.0}

    # every parameter of both nodes, set to the value it has: each refused by name, each shown read-only
    for node in NODES.split(","):
        names = [n for n in caller.call(ListParameters, f"/{node}/list_parameters", ListParameters.Request(),
                                        proc).result.names if n not in RCLPY_OWN]
        assert "start_after" in names and len(names) > 5
        before = _values(caller, proc, node, names)
        r = caller.call(SetParameters, f"/{node}/set_parameters", SetParameters.Request(
            parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in before.items()]), proc)
        assert [(x.successful, x.reason) for x in r.results] == [
            (False, f"{node}: parameter {n} cannot change in flight (read at start)") for n in names]
        d = caller.call(DescribeParameters, f"/{node}/describe_parameters", DescribeParameters.Request(names=names),
                        proc)
        assert all(x.read_only for x in d.descriptors) and len(d.descriptors) == len(names)
        assert _values(caller, proc, node, names) == before

    # use_sim_time is rclpy's: it takes it in flight (no node of the graph reads its ROS clock)
    r = caller.call(SetParameters, f"/{me}/set_parameters", SetParameters.Request(
        parameters=[Parameter("use_sim_time", value=True).to_parameter_msg()]), proc)
    assert r.results[0].successful
    assert proc.poll() is None


def test_a_plain_p_goes_to_every_node_of_the_container(tmp_path, ros_domain):
    """-p cutoff_hz:=5.0 reaches the EKF too, which does not declare it: refused, with the way to
    give it to one node (the -p node:name:=value form above)."""
    r = subprocess.run([BIN / "flight_container", "--nodes", NODES, "--ros-args", "-p", "cutoff_hz:=5.0"],
                       capture_output=True, text=True, timeout=60, cwd=tmp_path, env=_env(ros_domain))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    err = r.stderr.strip().splitlines()[-1]
    assert err.startswith("flight_container: ekf: unknown parameter(s) cutoff_hz; valid: ")
    assert err.endswith("goes to every node: give it to one as -p NODE:cutoff_hz:=VALUE")
