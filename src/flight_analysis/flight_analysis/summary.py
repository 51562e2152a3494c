"""The figures of one flight, from its bag: end, crash, energy, errors, timing, and what a damaged
bag lost (gaps).

A flight ends by its scenario's own rule (``FINISHED_REASONS``: its duration flown, or a crash)
or early; then ``interrupted`` says why (the plant's ``interrupted: ...`` end reason, the one
the launcher appended, or what the launcher saw) and every figure covers the flight up to there.
Only a flight that ended by its rule is a result (``ended_by_rule``): experiments fly the others again.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .fault_summary import fault_summary, format_faults
from .bag_reader import Flight, read_flight

#: the plant's end reasons of a flight that ended by its scenario's rule (laps are flown as a duration)
FINISHED_REASONS = ("duration", "crash")
NO_END = "missing (plant did not finish)"


def ended_by_rule(summary: dict) -> bool:
    """True for a flight that ended by its scenario's rule: a result, not an interrupted flight."""
    return summary.get("end") in FINISHED_REASONS and not summary.get("interrupted")


def mark_interrupted(summary: dict, reason: str) -> dict:
    """Say in ``summary`` that its flight ended early, and why (reason without 'interrupted: ')."""
    summary["interrupted"] = reason.removeprefix("interrupted: ")
    return summary


def energy(t: np.ndarray, u: np.ndarray) -> float:
    """Integral of ||u||^2 dt [s] for commands u (K, 4) held from t[k] to t[k+1] (zero-order hold)."""
    if len(t) < 2:
        return 0.0
    return float(np.sum(np.sum(u[:-1] ** 2, axis=1) * np.diff(t)))


def _normalized(flight: Flight, series) -> np.ndarray | None:
    """Rotor speeds [rpm] (K, 4) as u in [0, 1] with the rotor limits the plant announced."""
    lim = flight.rotor_limits()
    if series is None or lim is None:
        return None
    return (series.v - lim[0]) / (lim[1] - lim[0])


def normalized_commands(flight: Flight) -> np.ndarray | None:
    """The commands the plant applied (Flight.cmd) as u (K, 4)."""
    return _normalized(flight, flight.cmd)


def normalized_speeds(flight: Flight) -> np.ndarray | None:
    """The measured rotor speeds (rotor_speeds) as u (K, 4), on the scale of the commands."""
    return _normalized(flight, flight.rotors if flight.rotors is not None and len(flight.rotors) else None)


def estimator_errors(flight: Flight) -> dict | None:
    """RMSE of state/odom against ground truth at matching stamps: position [m], velocity [m/s],
    attitude [deg]."""
    if flight.state is None or flight.truth is None or len(flight.state) == 0:
        return None
    idx = np.searchsorted(flight.truth.t, flight.state.t)
    ok = (idx < len(flight.truth.t))
    idx = idx[ok]
    ok[ok] = np.abs(flight.truth.t[idx] - flight.state.t[ok]) < 1e-6
    if not ok.any():
        return None
    est = flight.state.v[ok]
    tru = flight.truth.v[np.searchsorted(flight.truth.t, flight.state.t[ok])]
    finite = np.all(np.isfinite(est), axis=1)  # corrupted (NaN) states, recorded as they came, are not errors
    if not finite.any():
        return None
    est, tru = est[finite], tru[finite]
    datt = np.angle(np.exp(1j * (est[:, 6:9] - tru[:, 6:9])))
    return {"position_rmse_m": float(np.sqrt(np.mean(np.sum((est[:, 0:3] - tru[:, 0:3]) ** 2, axis=1)))),
            "velocity_rmse_m_s": float(np.sqrt(np.mean(np.sum((est[:, 3:6] - tru[:, 3:6]) ** 2, axis=1)))),
            "attitude_rmse_deg": float(np.degrees(np.sqrt(np.mean(np.sum(datt ** 2, axis=1)))))}


def summarize_bag(path: str | Path) -> dict:
    """A JSON-able summary of a flight bag.

    ``gaps``: what a damaged bag lost (empty for an intact one), one dict per missing or cut
    segment: topics, from_s / to_s [s, bag receive time = sim time], messages_lost, why; every
    other figure is computed from what is intact."""
    flight = read_flight(path)
    end = flight.event("end") or {}
    crash = flight.event("crash")
    out: dict = {"bag": str(path), "messages": int(sum(flight.counts.values())),
                 "sim_time_s": end.get("t"), "end": end.get("reason", NO_END),
                 "crashed": crash is not None, "crash_reason": crash.get("reason") if crash else None,
                 "cmd_timeouts": end.get("cmd_timeouts"), "real_time_factor": end.get("real_time_factor")}
    u = normalized_commands(flight)
    if u is not None:
        out["energy"] = round(energy(flight.cmd.t, u), 4)
        out["saturated_fraction"] = round(float(np.mean((u <= 1e-3) | (u >= 1 - 1e-3))), 4)
        u_max = (flight.event("start") or {}).get("u_max")
        if u_max is not None:   # what the rotors can actually reach (battery sag), not the model's 1
            out["at_rotor_limit_fraction"] = round(float(np.mean(u >= u_max - 1e-3)), 4)
    u_meas = normalized_speeds(flight)
    if u_meas is not None:   # the same integral of what the rotors turned (the plant's rotor_speeds)
        out["energy_from_rotor_speeds"] = round(energy(flight.rotors.t, u_meas), 4)
    if flight.truth is not None and len(flight.truth):
        out["final_position"] = [round(float(v), 3) for v in flight.truth.v[-1, 0:3]]
        out["max_tilt_deg"] = round(float(np.degrees(np.max(np.abs(flight.truth.v[:, 6:8])))), 2)
    errs = estimator_errors(flight)
    if errs:
        out["estimator"] = {k: round(v, 4) for k, v in errs.items()}
    switches = [e for e in flight.events if e.get("event") == "target"]
    if switches:
        out["target_switches"] = len(switches)
    failsafes = [e for e in flight.events if e.get("event") == "failsafe"]
    out["failsafes"] = len(failsafes)
    start = flight.event("start") or {}
    faults = fault_summary(flight.events, 1.0 / float(start.get("control_rate", 500.0)))
    if faults is not None:
        out["faults"] = faults
    out["timing"] = timing(flight)
    out["commands"] = commands(flight, end)
    refused = flight.event("events_refused")
    out["events_refused"] = dict(refused.get("counts") or {}) if refused else {}
    out["streams_refused"] = streams_refused(flight.events)
    reason = out["end"]
    out["interrupted"] = (None if reason in FINISHED_REASONS else
                          "no end event in the bag (the plant did not finish)" if reason == NO_END
                          else reason.removeprefix("interrupted: "))
    out["gaps"] = [dict(g) for g in flight.gaps]
    if flight.gaps:
        out["gap_seconds"] = round(gap_seconds(flight.gaps), 6)
        out["messages_lost"] = sum(g["messages_lost"] or 0 for g in flight.gaps)
    return out


def streams_refused(events: list[dict]) -> dict[str, dict]:
    """topic -> {"reasons": {reason: n}, "by": [nodes]}: the stream messages refused at the gates
    (guard.StreamGate) of the run's nodes, from the recorder's ``streams_refused`` event (the
    recorder subscribes every topic: its counts are the wire's) and every node's own counts (the
    plant's ``end``, the others' ``timing``); a reason's count is the largest any node saw."""
    out: dict[str, dict] = {}

    def add(counts: dict, by: str) -> None:
        for topic, reasons in (counts or {}).items():
            entry = out.setdefault(topic, {"reasons": {}, "by": []})
            for why, n in reasons.items():
                entry["reasons"][why] = max(entry["reasons"].get(why, 0), int(n))
            if by not in entry["by"]:
                entry["by"].append(by)

    for e in events:
        kind = e.get("event")
        if kind == "streams_refused":
            add(e.get("counts"), "recorder")
        elif kind in ("timing", "end") and isinstance(e.get("refused"), dict):
            add(e["refused"], str(e.get("node") or e.get("src") or "plant"))
    return dict(sorted(out.items()))


def gap_seconds(gaps: list[dict]) -> float:
    """Total time [s] the gaps cover (overlapping gaps counted once)."""
    total, reach = 0.0, float("-inf")
    for g in sorted(gaps, key=lambda g: g["from_s"]):
        lo, hi = max(g["from_s"], reach), g["to_s"]
        if hi > lo:
            total += hi - lo
        reach = max(reach, hi)
    return total


def commands(flight: Flight, end: dict) -> dict:
    """What energy and saturation integrate, and what was refused: ``source`` applied (the plant's
    plant/applied_cmd, one command per tick) or recorded (older bags: every signed rotor_cmd);
    the rotor_cmd messages recorded; the plant's refusals (its end event), never integrated."""
    return {"source": "recorded" if flight.cmd_recorded is None else "applied",
            "ticks_applied": None if flight.cmd_recorded is None else len(flight.cmd),
            "rotor_cmd_recorded": len(flight.cmd_recorded if flight.cmd_recorded is not None else flight.cmd or []),
            "refused": {k: end.get(f"{k}_cmds") for k in ("foreign", "out_of_tick", "rejected")}}


def timing(flight: Flight) -> dict:
    """The flight's deadline figures: mode, command latency (tick publish -> its rotor_cmd, p50/p99/max
    ms), missed deadlines (commands later than one control period, or never), tick lateness
    against the wall clock (free-running) and each node's compute time per tick."""
    end = flight.event("end") or {}
    compute = {e["node"]: e["compute"] for e in flight.events if e.get("event") == "timing" and "node" in e}
    if "compute" in end:
        compute = {"plant": end["compute"], **compute}
    return {"mode": "lockstep" if end.get("lockstep", True) else "free-running",
            "ticks": end.get("ticks"), "cmd_latency_ms": end.get("cmd_latency"),
            "deadline_misses": end.get("deadline_misses"),
            "tick_lateness_ms": end.get("tick_lateness"), "compute_per_tick_ms": compute}


def format_summary(summary: dict) -> str:
    """Human-readable lines of a summary."""
    end = (f"interrupted: {summary['interrupted']} (every figure below covers the flight up to there)"
           if summary.get("interrupted") else summary["end"])
    lines = [f"bag: {summary['bag']}  ({summary['messages']} messages)",
             f"flown: {summary.get('sim_time_s')} sim s, end: {end}"
             + (f", CRASH ({summary['crash_reason']})" if summary["crashed"] else ", no crash"),
             f"real-time factor: {summary.get('real_time_factor')}, command timeouts: {summary.get('cmd_timeouts')}"]
    tm = summary.get("timing") or {}
    lat = tm.get("cmd_latency_ms") or {}
    if lat.get("n"):
        lines.append(f"{tm['mode']}: command latency p50 {lat['p50_ms']:.3f} / p99 {lat['p99_ms']:.3f} / max "
                     f"{lat['max_ms']:.3f} ms, {tm.get('deadline_misses')} of {tm.get('ticks') or lat['n']} ticks "
                     "past one control period")
        ticks, misses = tm.get("ticks") or 0, tm.get("deadline_misses") or 0
        if tm["mode"] == "free-running" and misses > 0.05 * ticks:
            # the usual cause: too few cores for the arrangement (separate processes pay ~15 DDS
            # deliveries a tick); the vehicle then flies on stale commands, and may crash of it
            lines.append(f"free-running: the graph did not keep up with the wall clock ({100 * misses / ticks:.0f}% "
                         "of ticks missed their deadline); fly it composed (--compose all) or in lockstep")
    if "energy" in summary:
        source = (summary.get("commands") or {}).get("source")
        lines.append(f"energy E = int ||u||^2 dt over the whole flight: {summary['energy']:.3f}; saturated "
                     f"commands (all rotors, whole flight): {100 * summary['saturated_fraction']:.1f}%"
                     + ("" if source != "applied" else " (of the commands the plant applied)"))
    if "energy_from_rotor_speeds" in summary:
        line = f"the same integral of the measured rotor speeds: {summary['energy_from_rotor_speeds']:.3f}"
        if "at_rotor_limit_fraction" in summary:
            line += (f"; commands at the rotors' reachable limit: {100 * summary['at_rotor_limit_fraction']:.1f}% "
                     f"(all rotors, whole flight)")
        lines.append(line)
    if "final_position" in summary:
        lines.append(f"final position (NED): {summary['final_position']} m, max tilt {summary['max_tilt_deg']} deg")
    if "estimator" in summary:
        e = summary["estimator"]
        lines.append(f"EKF vs truth: position {100 * e['position_rmse_m']:.2f} cm, velocity "
                     f"{100 * e['velocity_rmse_m_s']:.2f} cm/s, attitude {e['attitude_rmse_deg']:.2f} deg RMSE")
    if summary.get("faults"):
        lines += format_faults(summary["faults"])
    # in the first lines, under the end: what was refused (an intrusion, a confused node) is news
    c = summary.get("commands") or {}
    refused = {k: n for k, n in (c.get("refused") or {}).items() if n}
    if summary.get("events_refused"):
        lines.insert(2, "REFUSED flight/events (not the run's: kept apart on flight/events_refused, in no figure): "
                        + ", ".join(f"{n} {k}" for k, n in summary["events_refused"].items()))
    for topic, entry in reversed(list((summary.get("streams_refused") or {}).items())):
        lines.insert(2, f"REFUSED {topic}: " + ", ".join(f"{n} {k}" for k, n in entry["reasons"].items())
                        + f" (refused by {', '.join(entry['by'])}; kept apart on flight/refused, in no figure)")
    if refused:
        lines.insert(2, "REFUSED rotor_cmd (the plant did not fly them, no figure integrates them): "
                        + ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in refused.items()))
    # right under the bag line: every figure above was computed without these spans
    for k, g in enumerate(summary.get("gaps") or []):
        lost = "" if g.get("messages_lost") is None else f", {g['messages_lost']} messages lost"
        lines.insert(1 + k, f"GAP {g['from_s']:.3f}-{g['to_s']:.3f} s of {', '.join(g['topics']) or 'every topic'}: "
                            f"{g['why']}{lost}")
    return "\n".join(lines)
