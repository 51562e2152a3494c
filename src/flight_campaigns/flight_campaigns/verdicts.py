"""The pre-registered verdict rules (config/verdicts.yaml): how each claim of the paper is judged,
and how the robustness maps, the sag curve and the graph spot checks judge a point. Typed with the
stack's strict schema (``quad_model.schema.Section``); each rule can say itself in one line
(``text()``), which the reports print beside the verdict it gave.

A rule changes only in a commit of its own that says why, never in the same commit as the figures
it judges (docs/verdicts.md).
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Literal

import yaml
from pydantic import Field

from quad_model.schema import SchemaError, Section, Vec3, not_below, validate
from . import CONFIG_DIR


VERDICTS_FILE = CONFIG_DIR / "verdicts.yaml"
#: what an energy integral is computed from: the applied commands or the measured rotor speeds
Energy = Literal["commands", "rotor_speeds"]
ENERGY_WORDS = {"commands": "of the applied commands", "rotor_speeds": "of the measured rotor speeds"}


class Range(Section):
    """A closed interval [min, max]."""

    min: float
    max: float

    _order = not_below("max", "min")


class Steps(Section):
    """Values start, start + step, .. up to max."""

    start: float
    step: float = Field(gt=0.0)
    max: float

    _order = not_below("max", "start")

    def values(self) -> list[float]:
        n = int(round((self.max - self.start) / self.step)) + 1
        return [round(self.start + i * self.step, 6) for i in range(max(n, 0))]


class HoverNoOvershoot(Section):
    max_overshoot_m: float = Field(gt=0.0, description="m, no hover leg overshoots its waypoint by this much")

    def text(self) -> str:
        return f"every leg arrives and none overshoots by {self.max_overshoot_m:g} m or more"


class GapDivesOrOvershoots(Section):
    margin_m: float = Field(ge=0.0, description="m, the forward leg's dive or overshoot beyond the ideal plant's")

    def text(self) -> str:
        return f"forward leg's overshoot or dive exceeds the ideal plant's by more than {self.margin_m:g} m"


class AdaptiveReduces(Section):
    energy: Literal["commands"] = Field(description="hover legs' E(T): of the applied commands")

    def text(self) -> str:
        return f"adaptive overshoot and median forward-leg E(T) ({ENERGY_WORDS[self.energy]}) both below the nominal's"


class TrackEnergy(Section):
    energy: Energy

    def text(self) -> str:
        return f"G&CNet E(4 laps) {ENERGY_WORDS[self.energy]} below every finishing DFBC alpha's"


class WeightFailsEarly(Section):
    last_finishing_alpha: Range
    energy: Energy
    gcnet_less_energy_than_every_finishing_dfbc: bool
    gcnet_faster_than_every_finishing_dfbc: bool
    saturation_limit: Literal["plant", "model"] = Field(
        description="plant: at the rotors' reachable limit (u_max of the start event); model: at u = 1")
    min_failing_saturation: float = Field(ge=0.0, le=1.0)

    def text(self) -> str:
        a = self.last_finishing_alpha
        parts = [f"last finishing DFBC alpha in [{a.min:g}, {a.max:g}]",
                 f"the first failing one with a rotor at the {self.saturation_limit}'s limit in >= "
                 f"{100 * self.min_failing_saturation:g}% of its commands", "the G&CNet finishes 4 laps"]
        if self.gcnet_less_energy_than_every_finishing_dfbc:
            parts.append(f"with less E(4 laps) {ENERGY_WORDS[self.energy]} than every finishing DFBC")
        if self.gcnet_faster_than_every_finishing_dfbc:
            parts.append("and a faster lap 4 than every finishing DFBC")
        return "; ".join(parts[:2]) + "; " + " ".join(parts[2:])


class Altitude(Section):
    min_gate_passes: int = Field(ge=1)

    def text(self) -> str:
        return f"no crash and at least {self.min_gate_passes} gate passes"


class Claims(Section):
    hover_no_overshoot: HoverNoOvershoot
    gap_dives_or_overshoots: GapDivesOrOvershoots
    adaptive_reduces: AdaptiveReduces
    track_energy: TrackEnergy
    weight_fails_early: WeightFailsEarly
    altitude: Altitude


class StartBox(Section):
    """Half-widths of the uniform box the track maps' starts come from, around hover at the first
    corner."""

    position_m: Vec3
    velocity_m_s: Vec3
    attitude_rad: Vec3
    rates_rad_s: Vec3
    rotor_rpm: float = Field(ge=0.0)

    def text(self) -> str:
        f = (lambda v: "/".join(f"{x:g}" for x in v))
        return (f"uniform within +-{f(self.position_m)} m, +-{f(self.velocity_m_s)} m/s, +-{f(self.attitude_rad)} rad "
                f"(roll/pitch/yaw), +-{f(self.rates_rad_s)} rad/s and +-{self.rotor_rpm:g} rpm of hover at the "
                "first corner")


class Maps(Section):
    criterion: float = Field(gt=0.0, lt=1.0)
    confidence: float = Field(gt=0.0, lt=1.0)
    draws: int = Field(ge=1)
    seed_sets: int = Field(ge=1)
    saturation_fraction: float = Field(gt=0.0, le=1.0)
    offset_max_m: float = Field(gt=0.0)
    settled_speed_m_s: float = Field(gt=0.0)
    track_start_box: StartBox

    def text(self) -> str:
        return (f"a value is tolerated when the lower end of its success rate's {100 * self.confidence:g}% Wilson "
                f"interval is at least {self.criterion:g}; a failure is a crash, else saturation-limited (a rotor "
                f"at its reachable limit in >= {100 * self.saturation_fraction:g}% of the ticks), else a steady "
                f"offset (hover: still, under {self.settled_speed_m_s:g} m/s, within {self.offset_max_m:g} m but "
                "not 0.1 m), else no reach")


class SagCurve(Section):
    sag_percent: Steps
    alphas: Steps
    starts: int = Field(ge=1)
    criterion: float = Field(gt=0.0, le=1.0)
    paper_first_failing_alpha: float

    def text(self) -> str:
        return (f"an alpha finishes when at least {100 * self.criterion:g}% of its {self.starts} starts finish "
                "(4 laps, no crash, never 0.5 m off the reference); the first failing alpha is the smallest "
                "that does not")


class Spots(Section):
    starts: int = Field(ge=1)


class Verdicts(Section):
    claims: Claims
    maps: Maps
    sag_curve: SagCurve
    spots: Spots


def load_verdicts(path: Path = VERDICTS_FILE) -> Verdicts:
    """config/verdicts.yaml, validated; a malformed file is one line naming the key."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as exc:
        raise SchemaError(f"{path}: malformed YAML: {' '.join(str(exc).split())}") from None
    except OSError as exc:
        raise SchemaError(f"{path}: cannot read: {exc.strerror}") from None
    return validate(Verdicts, data, str(path))


@functools.lru_cache(maxsize=1)
def verdicts() -> Verdicts:
    """The committed rules, read once per process."""
    return load_verdicts()
