"""The run's key reaches the plant's and the controller's processes only, on an inherited pipe:
nothing an outsider can read (files, command lines, environments, open descriptors, parameter
services) holds it, and the controller's signed commands still fly the vehicle."""
from __future__ import annotations

import os
from pathlib import Path

import rclpy
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario
from quad_model import guard

from outsider import run_domain

KEY = "5eed" * 8   # the run's key, as the test makes the launcher draw it


def _pids_of_run(procs: dict) -> list[int]:
    """The run's processes and their children (the bag writer)."""
    pids = [p.pid for p in procs.values()]
    for pid in list(pids):
        try:
            pids += [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
        except OSError:
            pass
    return pids


def _readable(pid: int) -> list[bytes]:
    """Everything of a process an outsider of the same user reads without tracing it."""
    out = []
    for name in ("cmdline", "environ"):
        out.append(Path(f"/proc/{pid}/{name}").read_bytes())
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            f = os.open(f"/proc/{pid}/fd/{fd}", os.O_RDONLY | os.O_NONBLOCK)
        except OSError:
            continue   # a socket, or not ours to open
        try:
            if Path(f"/proc/{pid}/fd/{fd}").resolve().as_posix().startswith("/proc"):   # pipe:[...]
                out.append(os.read(f, 4096))
        except OSError:
            pass   # an empty pipe (EAGAIN), a directory
        finally:
            os.close(f)
    return out


def _parameters(domain: int, nodes: list[str]) -> dict[str, list]:
    """Every parameter value of each node, through its parameter services (as an outsider)."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("outsider", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    out = {}
    try:
        for name in nodes:
            lister = node.create_client(ListParameters, f"/{name}/list_parameters")
            getter = node.create_client(GetParameters, f"/{name}/get_parameters")
            assert lister.wait_for_service(timeout_sec=20.0) and getter.wait_for_service(timeout_sec=20.0), name
            fut = lister.call_async(ListParameters.Request())
            ex.spin_until_future_complete(fut, timeout_sec=20.0)
            names = list(fut.result().result.names)
            fut = getter.call_async(GetParameters.Request(names=names))
            ex.spin_until_future_complete(fut, timeout_sec=20.0)
            out[name] = [(n, str(v)) for n, v in zip(names, fut.result().values)]
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return out


def test_the_run_key_is_nowhere_an_outsider_can_read(tmp_path, monkeypatch):
    monkeypatch.setattr(guard, "new_key", lambda: KEY)
    seen: dict = {}

    def inspect(procs: dict) -> None:
        pids = _pids_of_run(procs)
        domain = run_domain(pids[0])
        seen["proc"] = [blob for pid in pids for blob in _readable(pid)]
        seen["params"] = _parameters(domain, ["plant", "gcnet_controller", "ekf", "recorder"])

    res = run_scenario(load_scenario("hover_point", {"duration": 1.0}), tmp_path, "run", progress=False,
                       on_started=inspect)
    # the controller's commands were signed with the key and obeyed: a clean flight
    assert res.summary["end"] == "duration" and res.summary["cmd_timeouts"] == 0
    assert not any((res.summary["commands"]["refused"] or {}).values())
    assert len(seen["proc"]) >= 4 and set(seen["params"]) == {"plant", "gcnet_controller", "ekf", "recorder"}
    key = KEY.encode()
    assert not any(key in blob for blob in seen["proc"]), "the key is readable in /proc"
    for node, values in seen["params"].items():
        assert values and not any(KEY in v or n.endswith("_key") for n, v in values), (node, values)
    for f in tmp_path.rglob("*"):
        if f.is_file():
            assert key not in f.read_bytes(), f"the key is in {f}"
