"""A recorded run, interpreted: its machine, design, case and trajectory, and its signals as arrays.

Built from what ``driver.recording.reader.read_log`` returns; used by the replay check, the report and the
exports. Works on unfinished files (whatever ticks were recovered).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from driver.recording import schema
from driver.recording.reader import LogContents, read_log
from machine.errors import MotionCardError
from machine.model import Machine, parse_machine


@dataclass
class AxisSignals:
    """One axis's signals of a run, tick by tick, as read from its log."""
    name: str
    tick: np.ndarray
    reference_mm: np.ndarray
    shaped_reference_mm: np.ndarray
    position_mm: np.ndarray
    velocity_mm_s: np.ndarray
    controller_output_mm_s: np.ndarray
    disturbance_estimate_mm_s: np.ndarray
    dac_v: np.ndarray
    dac_code: np.ndarray
    fresh: np.ndarray
    status: np.ndarray


def _column(rows: list[dict], key: str, dtype=float) -> np.ndarray:
    return np.array([r[key] for r in rows], dtype=dtype)


class RunLog:
    """A recorded run read back: its machine, design, case, mode and trajectory from the metadata, and
    its signals as arrays (per axis, timing, path errors). The replay check and the report start here."""

    def __init__(self, contents: LogContents):
        self.contents = contents
        self.path = contents.path

    @classmethod
    def open(cls, path: str | Path) -> "RunLog":
        """The run log of the MCAP file ``path``."""
        return cls(read_log(path))

    # -- metadata ----------------------------------------------------------------------------------
    def _meta(self, name: str) -> dict[str, str]:
        try:
            return self.contents.metadata[name]
        except KeyError:
            raise MotionCardError(f"{self.path}: no '{name}' metadata record: not a motioncard run log") from None

    @cached_property
    def machine(self) -> Machine:
        m = self._meta("machine")
        return parse_machine(m["toml"], source=f"{self.path} (recorded machine {m.get('name', '?')})")

    @cached_property
    def design(self) -> dict[str, Any]:
        from design.document import validate_document
        return validate_document(json.loads(self._meta("design")["json"]))

    @property
    def run(self) -> dict[str, str]:
        """The run's metadata record (case, mode, ...)."""
        return self._meta("run")

    @property
    def case(self) -> str:
        """The case the run ran."""
        return self.run["case"]

    @property
    def mode(self) -> str:
        """realtime or lockstep ("?" for a log without it)."""
        return self.run.get("mode", "?")

    @cached_property
    def params(self) -> dict[str, Any]:
        return json.loads(self.run.get("params", "{}"))

    @cached_property
    def trajectory(self):
        from driver.motion.rebuild import trajectory_from_params
        return trajectory_from_params(self.machine, self.params)

    @property
    def label(self) -> str:
        """The run in a few words, as reports and plots name it."""
        p = self.params
        if p.get("kind") == "circle":
            return f"case {self.case} {p['feed_mm_min']:g} mm/min {p['direction'].upper()}"
        return f"case {self.case} {Path(p.get('source', self.path)).name}"

    # -- signals -------------------------------------------------------------------------------------
    @cached_property
    def axes(self) -> list[AxisSignals]:
        out = []
        for name in self.machine.axis_names:
            rows = self.contents.decoded(schema.axis_topic(name))
            out.append(AxisSignals(
                name=name, tick=_column(rows, "tick", int), reference_mm=_column(rows, "reference_mm"),
                shaped_reference_mm=_column(rows, "shaped_reference_mm"), position_mm=_column(rows, "position_mm"),
                velocity_mm_s=_column(rows, "velocity_mm_s"),
                controller_output_mm_s=_column(rows, "controller_output_mm_s"),
                disturbance_estimate_mm_s=_column(rows, "disturbance_estimate_mm_s"),
                dac_v=_column(rows, "dac_v"), dac_code=_column(rows, "dac_code", int),
                fresh=_column(rows, "fresh", bool), status=_column(rows, "status", int)))
        n = min(len(a.tick) for a in out) if out else 0
        for a in out:                                   # an unfinished file may end mid-tick
            for field in a.__dataclass_fields__:
                if field != "name":
                    setattr(a, field, getattr(a, field)[:n])
        return out

    @property
    def ticks(self) -> int:
        """How many ticks were logged."""
        return len(self.axes[0].tick) if self.axes else 0

    @cached_property
    def timing(self) -> dict[str, np.ndarray]:
        rows = self.contents.decoded(schema.TIMING_TOPIC)
        keys = ("tick", "lateness_us", "rtt_us", "compute_us", "handoff_us", "missed_slots", "fresh_axes")
        out = {k: _column(rows, k) for k in keys}
        out["feedback"] = np.array([r["feedback"] for r in rows])
        return out

    @cached_property
    def path_errors(self) -> dict[str, np.ndarray]:
        rows = self.contents.decoded(schema.PATH_TOPIC)
        return {"tick": _column(rows, "tick", int), "contour_error_mm": _column(rows, "contour_error_mm"),
                "tracking_error_mm": _column(rows, "tracking_error_mm"), "measured": _column(rows, "measured", bool)}

    def positions(self) -> np.ndarray:
        """Measured positions (ticks, axes), mm."""
        return np.stack([a.position_mm for a in self.axes], axis=1)

    def references(self) -> np.ndarray:
        """References (ticks, axes), mm."""
        return np.stack([a.reference_mm for a in self.axes], axis=1)

    def fresh(self) -> np.ndarray:
        """Per tick: every axis's feedback was fresh."""
        return np.logical_and.reduce([a.fresh for a in self.axes])
