"""The scenario's ``controller: {type: dfbc, ...}`` section (quad_model.controller_plugin): the
DFBC baseline flies its own minimum-snap plan of the track. Pure (no rclpy)."""
from __future__ import annotations

from typing import Any

from pydantic import Field

from quad_model.controller_plugin import ControllerError, ControllerSection, Flight
from quad_model.schema import tag


class DfbcControl(ControllerSection):
    """The DFBC baseline (minimum-snap plan + INDI)."""

    NODE = "dfbc_indi"

    type: tag("dfbc") = Field(description="dfbc")
    laps_flown: int | None = Field(None, ge=1, le=100, description="fly this many laps of the plan (sets the "
                                                                    "duration when the scenario does not)")
    params: dict[str, Any] = Field({}, description="more parameters of dfbc_indi (docs/nodes.md), e.g. alpha")

    def _alpha(self) -> float | None:
        """params.alpha (default 1), or None where it is not a positive number."""
        alpha = self.params.get("alpha", 1.0)
        ok = isinstance(alpha, (int, float)) and not isinstance(alpha, bool) and alpha > 0
        return float(alpha) if ok else None

    def resolved(self, flight: Flight, node_defaults: dict[str, Any]) -> "DfbcControl":
        if self._alpha() is None:
            raise ControllerError("params.alpha", f"must be positive, got {self.params.get('alpha')!r}")
        return self

    def default_duration(self) -> float | None:
        """``laps_flown`` laps of the time-scaled plan, + 1 s to settle at the end."""
        if self.laps_flown is None:
            return None
        alpha = self._alpha()
        if alpha is None:
            return None   # refused by ``resolved``
        from .controller import DfbcSetup

        track = DfbcSetup.load().track
        return float(self.laps_flown) * track.total_time / track.laps / alpha + 1.0

    def node_parameters(self, flight: Flight) -> dict[str, Any]:
        # the DFBC plans its own track: give it the corners when the scenario shifted them
        return {"corners": [float(v) for c in flight.corners for v in c]} if flight.track_shifted else {}
