"""``flight-reliability``: the fault matrix and the soak of config/reliability.yaml, flown through the
ROS 2 graph, and their report.

    flight-reliability run                      # every case, then the soak, then the report
    flight-reliability run --only matrix        # or: soak
    flight-reliability report --reports reports # rebuild reports/reliability.md from the bags

Flights go to bags/reliability/<case> (the soak's memory samples to bags/reliability/soak.run/
memory.csv); a case whose summary exists is not flown again, so an interrupted run goes on where
it stopped. The report (default out/reports; the committed one: --reports reports) holds the
matrix with each case's outcome, the figures (faults tried, survived, messages lost) and the
soak's memory curve per node (PNG).
"""
from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import threading
import time
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field

from quad_model.schema import Section, validate
from quad_model.schema import MAX_DURATION

from flight_bringup.launcher import LaunchError, run_scenario
from flight_bringup.scenario import ARRANGEMENTS, ScenarioError, load_scenario
from . import CONFIG_DIR

RELIABILITY_FILE = CONFIG_DIR / "reliability.yaml"
PERIOD = 0.002
STREAMS = ("imu", "rotors", "truth", "state", "cmd")
#: the soak's per-tick streams, as recorded topics
SOAK_STREAMS = ("/clock", "/imu", "/rotor_speeds", "/ground_truth/odom", "/state/odom", "/moment_ext", "/rotor_cmd")


class Case(Section):
    """One case of the fault matrix: a scenario, its overrides (faults, on_death) and the outcome
    it must have."""

    scenario: str = Field(min_length=1, description="a scenario name or YAML path")
    expect: Literal["recover", "end", "continue", "unchanged"] = Field(description="the defined outcome")
    compare: str | None = Field(None, description="unchanged: the case whose lockstep streams it must equal")
    set: dict[str, Any] = Field({}, description="scenario keys deep-merged over the scenario")


class Soak(Section):
    """The long flight of the soak."""

    scenario: str = Field(min_length=1, description="a scenario name or YAML path")
    duration: float = Field(gt=0.0, le=MAX_DURATION, description="s of sim time")
    compose: Literal[ARRANGEMENTS] = Field("separate", description="process arrangement")
    sample_s: float = Field(2.0, gt=0.0, le=600.0, description="s of wall time between memory samples")


class MatrixFile(BaseModel):
    """reliability.yaml: ``cases``, ``soak`` and any top-level YAML anchors."""

    model_config = ConfigDict(strict=True, extra="allow")
    cases: Annotated[dict[str, Case], Field(min_length=1)]
    soak: Soak


def load_matrix(path: Path = RELIABILITY_FILE) -> dict:
    """{"cases": {name: spec}, "soak": spec}, validated by the schema above (every case's scenario
    loads with its overrides, a compared case exists)."""
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: malformed YAML: {' '.join(str(exc).split())}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    m = validate(MatrixFile, data, str(path), error=ScenarioError)
    cases = {name: c.model_dump() for name, c in m.cases.items()}
    for name, c in cases.items():
        if c["expect"] == "unchanged" and c["compare"] not in cases:
            raise ScenarioError(f"{path}: cases.{name}.compare: must name another case, got {c['compare']!r}")
        try:
            load_scenario(c["scenario"], c["set"])
        except ScenarioError as exc:
            raise ScenarioError(f"{path}: cases.{name}: {exc}") from None
    return {"cases": cases, "soak": m.soak.model_dump()}


def _summary(run_dir: Path) -> dict | None:
    p = run_dir / "summary.json"
    return json.loads(p.read_text()) if p.is_file() else None


def fly_case(name: str, spec: dict, out: Path) -> dict:
    """Fly one case unless done; -> its record {summary, error}."""
    record = out / f"{name}.run" / "case.json"
    if record.is_file():
        return json.loads(record.read_text())
    shutil.rmtree(out / name, ignore_errors=True)
    shutil.rmtree(out / f"{name}.run", ignore_errors=True)
    error = None
    try:
        run_scenario(load_scenario(spec["scenario"], spec.get("set") or {}), out, name, progress=False)
    except LaunchError as exc:
        error = str(exc).splitlines()[0]
    summary = _summary(out / f"{name}.run")
    if summary is None:  # the run ended early: summarize what the bag holds
        from flight_analysis.summary import summarize_bag

        summary = summarize_bag(out / name) if (out / name / "metadata.yaml").is_file() else {}
    rec = {"case": name, "summary": summary, "error": error}
    record.parent.mkdir(parents=True, exist_ok=True)
    record.write_text(json.dumps(rec, indent=1))
    return rec


class MemorySampler(threading.Thread):
    """Samples the resident memory (VmRSS) of every process of a run every ``period`` wall seconds
    into a CSV: wall_s, process, rss_mb."""

    def __init__(self, path: Path, period: float):
        super().__init__(daemon=True)
        self.path, self.period = path, period
        self.procs: dict = {}
        self.stop_event = threading.Event()

    def start_with(self, procs: dict) -> None:
        self.procs = procs
        self.start()

    def run(self) -> None:
        t0 = time.monotonic()
        with self.path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["wall_s", "process", "rss_mb"])
            while not self.stop_event.wait(self.period):
                now = round(time.monotonic() - t0, 2)
                for name, p in self.procs.items():
                    # a process and its children (the recorder's bag writer process)
                    for k, pid in enumerate([p.pid, *_children(p.pid)]):
                        rss = _rss_mb(pid)
                        if rss is not None:
                            w.writerow([now, name if k == 0 else f"{name} (child {k})", round(rss, 2)])
                f.flush()


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for t in Path(f"/proc/{pid}/task").iterdir()
                for c in (t / "children").read_text().split()]
    except OSError:
        return []


def _rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def fly_soak(spec: dict, out: Path) -> dict:
    """The soak flight with its memory samples; -> its summary (flown once, then read back)."""
    done = _summary(out / "soak.run")
    if done is not None and (out / "soak.run" / "memory.csv").is_file():
        return done
    shutil.rmtree(out / "soak", ignore_errors=True)
    shutil.rmtree(out / "soak.run", ignore_errors=True)
    (out / "soak.run").mkdir(parents=True)
    sampler = MemorySampler(out / "soak.run" / "memory.csv", spec["sample_s"])
    s = load_scenario(spec["scenario"], {"duration": float(spec["duration"])})
    try:
        res = run_scenario(s, out, "soak", compose=spec["compose"], on_started=sampler.start_with)
    finally:
        sampler.stop_event.set()
        if sampler.is_alive():
            sampler.join(5.0)
    return res.summary


# -- judging ------------------------------------------------------------------------------------

def lost_before(flight, t: float) -> int:
    """Ticks missing from the recorded streams before sim time t (each stream from its first stamp)."""
    missing = 0
    for attr in STREAMS:
        s = getattr(flight, attr)
        if s is None or not len(s):
            continue
        ts = np.unique(np.round(s.t[s.t < t - 1e-9] / PERIOD).astype(int))
        if len(ts):
            missing += int(ts[-1] - ts[0] + 1 - len(ts))
    return missing


def evidence(name: str, spec: dict, out: Path) -> dict:
    """What a case's bag shows (the part of judging that reads bags): ``readable`` (its start event
    read back), ``lost`` (ticks missing before the first fault; None without faults or bag),
    ``identical`` (an ``unchanged`` case: its truth, state and command streams equal those of the
    case it compares with, stamp for stamp and bit for bit; else None)."""
    from flight_analysis.bag_reader import read_flight

    faults = (spec.get("set") or {}).get("faults") or []
    t_fault = min((f["at"] for f in faults), default=None)
    bag = out / name
    readable, lost, identical = False, None, None
    if (bag / "metadata.yaml").is_file():
        fl = read_flight(bag)
        readable = fl.event("start") is not None
        if t_fault is not None:
            lost = lost_before(fl, t_fault)
        if spec["expect"] == "unchanged":
            other = out / spec["compare"]
            base = read_flight(other) if (other / "metadata.yaml").is_file() else None
            identical = base is not None and all(
                getattr(base, a) is not None and getattr(fl, a) is not None
                and np.array_equal(getattr(base, a).t, getattr(fl, a).t)
                and np.array_equal(getattr(base, a).v, getattr(fl, a).v) for a in ("truth", "state", "cmd"))
    return {"readable": readable, "lost": lost, "identical": identical}


def verdict(name: str, spec: dict, rec: dict, ev: dict) -> dict:
    """One row of the matrix from a case's record (``fly_case``: its summary and launch error) and
    its bag's ``evidence``: what happened and whether it is what the case expects ("as defined").

    Every case: the bag readable, each fault of the case recorded, no tick lost before the first
    fault. Then by ``expect``: ``recover``: flown to the end (duration, no crash, no error), every
    failsafe cleared, each one within one control period of its fault; ``continue``: a node died,
    the flight went on to its end or a crash without an error, each fault's failsafe within one
    period; ``end``: the run ended with an error saying a node died; ``unchanged``: flown to the
    end with streams identical to the compared case's. A rogue commander besides: it sent
    commands, and the plant refused (and counted as foreign) at least as many as it sent."""
    s = rec.get("summary") or {}
    fsum = s.get("faults") or {}
    fs = fsum.get("faults") or []
    faults = (spec.get("set") or {}).get("faults") or []
    error = rec.get("error")
    recorded = len(fs) == len(faults)
    finished = error is None and s.get("end") == "duration" and not s.get("crashed")
    after = [f.get("failsafe_after_periods") for f in fs]
    recovered = all(f.get("recovered_t") is not None or f.get("first_failsafe_t") is None for f in fs)
    expect = spec["expect"]
    if expect == "recover":
        ok = finished and recovered and all(a is None or a <= 1 for a in after)
        outcome = "recovered" if ok else ("crash" if s.get("crashed") else "not recovered" if finished else "ended")
    elif expect == "continue":
        deaths = fsum.get("node_deaths") or []
        ok = (error is None and s.get("end") in ("duration", "crash") and bool(deaths)
              and all(a is not None and a <= 1 for a in after))
        outcome = ("flew on without it to " + ("a crash" if s.get("crashed") else "its end")) if ok else "stopped"
    elif expect == "end":
        ok = error is not None and "died" in error
        outcome = "ended as its policy says" if ok else "flew on"
    else:
        identical = bool(ev.get("identical"))
        ok = finished and identical
        outcome = ("identical to " if identical else "differs from ") + str(spec.get("compare"))
    refused = fsum.get("refused_cmds") or {}
    rogue = any(f.get("fault") == "rogue" for f in fs)
    sent = sum(f.get("sent") or 0 for f in fs if f.get("fault") == "rogue")
    if rogue:
        ok = ok and sent > 0 and (refused.get("foreign") or 0) >= sent   # every rogue command refused
    ok = bool(ok and ev.get("readable") and (not faults or recorded) and ev.get("lost") in (None, 0))
    streams = {t: dict(e.get("reasons") or {}) for t, e in (s.get("streams_refused") or {}).items()}
    return {"case": name, "fault": ", ".join(f["label"] for f in fs) or "none", "expect": expect,
            "compose": s.get("compose") or (spec.get("set") or {}).get("compose") or "all",
            "policy": ", ".join(f"{k}: {v}" for k, v in ((spec.get("set") or {}).get("on_death") or {}).items()) or "end",
            "failsafe_after_periods": after, "recovered": recovered, "outcome": outcome, "ok": ok,
            "lost_before_fault": ev.get("lost"), "bag_readable": bool(ev.get("readable")), "fault_recorded": recorded,
            "refused_foreign": refused.get("foreign"), "refused_out_of_tick": refused.get("out_of_tick"),
            "rogue_sent": sent if rogue else None, "streams_refused": streams,
            "failsafes": s.get("failsafes"), "respawns": len(fsum.get("respawns") or []),
            "wall_s": s.get("wall_s")}


def judge(name: str, spec: dict, rec: dict, out: Path) -> dict:
    """One row of the matrix: ``verdict`` on the case's record and what its bag shows."""
    return verdict(name, spec, rec, evidence(name, spec, out))


def streams_cell(streams: dict) -> str:
    """The refused stream messages of a row: ``/rotor_cmd: 500 unsigned; /imu: 3 bad tag``, '-' none."""
    return "; ".join(f"{t}: " + ", ".join(f"{n} {why}" for why, n in sorted(r.items()))
                     for t, r in sorted(streams.items()) if r) or "-"


# -- report -------------------------------------------------------------------------------------

def soak_figures(out: Path) -> dict | None:
    """Per process: RSS at the start, at half time and at the end, and its growth over the second
    half; the bag's completeness (messages per stream against ticks)."""
    path = out / "soak.run" / "memory.csv"
    s = _summary(out / "soak.run")
    if not path.is_file() or s is None:
        return None
    rows = list(csv.DictReader(path.open()))
    per: dict[str, list[tuple[float, float]]] = {}
    for r in rows:
        per.setdefault(r["process"], []).append((float(r["wall_s"]), float(r["rss_mb"])))
    mem = {}
    for proc, pts in per.items():
        t, m = np.array(pts).T
        half = t >= t[-1] / 2
        slope = np.polyfit(t[half], m[half], 1)[0] * 60.0 if half.sum() > 2 else float("nan")
        mem[proc] = {"first_mb": round(float(m[0]), 1), "mid_mb": round(float(m[half][0]), 1),
                     "last_mb": round(float(m[-1]), 1), "second_half_mb_per_min": round(float(slope), 3)}
    from flight_analysis.bag_reader import read_flight

    # counting is enough (and a 10-minute bag holds ~2 million messages): every stream carries
    # one message per tick
    fl = read_flight(out / "soak", only={"moment_ext"})
    end = fl.event("end") or {}
    ticks = int(end.get("ticks", 0))
    counts = {t.strip("/"): fl.counts.get(t, 0) for t in SOAK_STREAMS}
    # the moment estimate starts with the EKF's first estimate, not at tick 0
    first = {"moment_ext": int(round(fl.moment_ext.t[0] / PERIOD)) if fl.moment_ext is not None and len(fl.moment_ext) else 0}
    return {"summary": s, "memory": mem, "per": per, "ticks": ticks, "counts": counts,
            "lost": sum(max(0, ticks - first.get(k, 0) - c) for k, c in counts.items())}


def _memory_plot(per: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for proc, pts in sorted(per.items()):
        t, m = np.array(pts).T
        ax.plot(t / 60.0, m, label=proc)
    ax.set_xlabel("wall time [min]")
    ax.set_ylabel("resident memory [MB]")
    ax.set_title("soak: memory of every node's process")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _timeline_plot(out: Path, cases: list[str], path: Path) -> None:
    """Altitude of a few faulted flights, with their faults and failsafes marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from flight_analysis.bag_reader import read_flight

    fig, axes = plt.subplots(len(cases), 1, figsize=(8, 2.2 * len(cases)), sharex=True)
    for ax, name in zip(np.atleast_1d(axes), cases):
        fl = read_flight(out / name, only={"truth"})
        ax.plot(fl.truth.t, -fl.truth.v[:, 2], lw=1.0, color="k", label="height (truth)")
        for e in fl.events:
            if e.get("event") == "fault" and "action" not in e or e.get("action") in ("kill", "stop", "starve"):
                ax.axvline(e["t"], color="tab:red", lw=1.2)
            elif e.get("event") in ("failsafe", "commander_lost"):
                ax.axvline(e["t"], color="tab:orange", ls="--", lw=1.0)
            elif e.get("event") in ("failsafe_cleared", "commander_back", "respawned"):
                ax.axvline(e["t"], color="tab:green", ls=":", lw=1.2)
        ax.set_ylabel("height [m]")
        ax.set_title(f"{name}: fault (red), failsafe (orange), recovery (green)", fontsize=9)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[-1].set_xlabel("sim time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(matrix: dict, out: Path, reports: Path) -> Path:
    cases = matrix["cases"]
    recs = {n: json.loads((out / f"{n}.run" / "case.json").read_text()) for n in cases
            if (out / f"{n}.run" / "case.json").is_file()}
    rows = [judge(n, cases[n], recs[n], out) for n in cases if n in recs]
    reports.mkdir(parents=True, exist_ok=True)
    figdir = reports / "reliability"
    figdir.mkdir(exist_ok=True)
    tried = [r for r in rows if r["fault"] != "none"]
    lines = ["# Reliability: faults flown on purpose, and a soak", "",
             f"Made by `flight-reliability run` / `flight-reliability report --reports {reports}` from the bags in "
             f"`{out}` (cases and soak: `src/flight_campaigns/config/reliability.yaml`). Every flight is the real graph "
             "in lockstep, in the arrangement its row names (all: one container, each faulted node and a rogue "
             "commander in a process of its own; separate: every node in its own process); what each fault does and "
             "each node's defined answer to it is in docs/scenarios.md (Faults), what each case must show to be "
             "'as defined' in `flight_campaigns.reliability.verdict`.", "",
             f"**{len(tried)} faults tried, {sum(r['ok'] for r in tried)} handled as defined**, "
             f"{sum((r['lost_before_fault'] or 0) for r in tried)} messages lost before a fault, "
             f"{sum(r['bag_readable'] for r in rows)} of {len(rows)} bags readable to their end.", "",
             "| case | arrangement | fault | on death | failsafe after [periods] | outcome | lost before fault | "
             "refused rotor_cmd (foreign / off-tick; rogue sent) | refused at the stream gates (topic: count reason) | "
             "respawns | as defined |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        after = ", ".join("-" if a is None else str(a) for a in r["failsafe_after_periods"]) or "-"
        refused = f"{r['refused_foreign'] or 0} / {r['refused_out_of_tick'] or 0}"
        if r["rogue_sent"] is not None:
            refused += f"; {r['rogue_sent']}"
        lost = "-" if r["lost_before_fault"] is None else r["lost_before_fault"]
        lines.append(f"| {r['case']} | {r['compose']} | {r['fault']} | {r['policy']} | {after} | {r['outcome']} | "
                     f"{lost} | {refused} | {streams_cell(r['streams_refused'])} | {r['respawns']} | "
                     f"{'yes' if r['ok'] else '**no**'} |")
    lines += ["", "Failsafe after: control periods from the fault's first tick to the first failsafe (the "
              "controller's, or the plant's own `commander_lost` when the controller is the one gone); 0 means "
              "the faulted tick itself was answered by it; '-' no failsafe (none needed: the fault changed "
              "nothing the controller uses, e.g. the EKF dead-reckons through a pose dropout). Outcome "
              "'recovered': flown to the end without a crash, every failsafe cleared.", "",
              "Intruders (the rogue commander: another process on the run's domain publishing full-throttle "
              "rotor_cmd for every tick of its window; 'signed': with the run's key under its own name, as a "
              "confused second controller of the run would): the plant refuses every one and counts it as "
              "foreign; in the separate arrangement its stream gate and the recorder's also count each by reason "
              "(unsigned, or 'unknown sender' for a signed one: rotor_cmd's one sender is the run's controller). "
              "The case is as defined only when the plant refused at least as many commands as the rogue sent "
              "and the flight is the fault-free one, bit for bit."]
    timeline = [n for n in ("kill_ekf_respawn", "freeze_controller", "drop_state") if n in recs]
    if timeline:
        _timeline_plot(out, timeline, figdir / "fault_timelines.png")
        lines += ["", "![faulted flights](reliability/fault_timelines.png)"]
    soak = soak_figures(out)
    if soak is not None:
        _memory_plot(soak["per"], figdir / "soak_memory.png")
        s = soak["summary"]
        lines += ["", f"## Soak: {s.get('sim_time_s')} s of sim time in lockstep, one process per node", "",
                  f"{s.get('wall_s')} s of wall time ({s.get('real_time_factor')}x real time), end: {s.get('end')}, "
                  f"crash: {s.get('crashed')}, command timeouts: {s.get('cmd_timeouts')}; {soak['ticks']} ticks, "
                  f"recorded per stream: " + ", ".join(f"{k} {v}" for k, v in soak["counts"].items())
                  + f"; ticks missing from the bag: {soak['lost']}.", "",
                  "| process | RSS first [MB] | at half time [MB] | last [MB] | growth over the second half [MB/min] |",
                  "|---|---|---|---|---|"]
        for proc, m in sorted(soak["memory"].items()):
            lines.append(f"| {proc} | {m['first_mb']} | {m['mid_mb']} | {m['last_mb']} | {m['second_half_mb_per_min']} |")
        lines += ["", "![soak memory](reliability/soak_memory.png)"]
    path = reports / "reliability.md"
    path.write_text("\n".join(lines) + "\n")
    (figdir / "matrix.json").write_text(json.dumps(rows, indent=1))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flight-reliability", description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=["run", "report", "list"])
    ap.add_argument("--only", choices=["matrix", "soak"], help="fly only the fault matrix or only the soak")
    ap.add_argument("--out", default="bags/reliability", help="where the bags go")
    ap.add_argument("--reports", default="out/reports", help="where the report goes (the committed one: reports)")
    ap.add_argument("--fresh", action="store_true", help="fly again what was flown before")
    args = ap.parse_args(argv)
    try:
        matrix = load_matrix()
    except ScenarioError as exc:
        print(f"flight-reliability: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if args.action == "list":
        for n, c in matrix["cases"].items():
            print(f"{n:26s} expect {c['expect']:9s} {c['scenario']}")
        return 0
    if args.fresh:
        shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    try:
        if args.action == "run" and args.only != "soak":
            cases = matrix["cases"]
            for k, (name, spec) in enumerate(cases.items(), 1):
                t0 = time.monotonic()
                done = (out / f"{name}.run" / "case.json").is_file()
                rec = fly_case(name, spec, out)
                s = rec["summary"] or {}
                status = rec["error"] or (f"crash ({s.get('crash_reason')})" if s.get("crashed") else "finished")
                print(f"[{k}/{len(cases)}] {name:26s} {status[:60]:60s} "
                      f"{'(recorded earlier)' if done else f'{time.monotonic() - t0:5.1f} s wall'}", flush=True)
        if args.action == "run" and args.only != "matrix":
            spec = matrix["soak"]
            print(f"soak: {spec['duration']:g} s of sim time of {spec['scenario']} ({spec.get('compose', 'separate')})",
                  flush=True)
            s = fly_soak(spec, out)
            print(f"soak: {s.get('end')}, {s.get('wall_s')} s wall", flush=True)
        path = write_report(matrix, out, Path(args.reports))
    except (LaunchError, ScenarioError) as exc:
        print(f"flight-reliability: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("flight-reliability: interrupted; finished flights are kept, run the same command to go on",
              file=sys.stderr)
        return 130
    print("\n".join(line for line in path.read_text().splitlines() if line.startswith("|") or line.startswith("**")))
    print(f"\nreport: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
