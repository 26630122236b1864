"""The identification experiment as a run: plans from the machine's limits, the run over the bus.

The run is an ordinary one (``motioncard.run.runner.run_case``: own emulator or ``--attach``, the 1 ms
scheduler, the recorder), with the identification controller and trajectory, and ``run.kind =
"identify"`` in its metadata, so its log can be estimated again offline (``identify --from``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from design.identification.excitation import ExcitationPlan, plan_excitation
from driver.bus.config import BusChoice
from driver.card.realtime import RealtimeSettings
from driver.control.cases import Case
from driver.control.identification import DEFAULT_LOOP_HZ, IdentificationController
from driver.control.scheduler import Mode
from driver.motion.identification import identification_trajectory
from machine.errors import MotionCardError
from machine.model import Machine
from motioncard.identify.defaults import DEFAULT_SECONDS
from motioncard.run.runner import RunOutcome, RunSpec, run_case


def plans_for(machine: Machine, axes: list[str] | None = None, seconds: float = DEFAULT_SECONDS,
              band_hz: float | None = None, amplitude_mm_s: float | None = None,
              speeds_mm_s: tuple[float, float] | None = None) -> dict[str, ExcitationPlan]:
    """One plan per axis asked for (default every axis), from the machine's limits."""
    names = axes or list(machine.axis_names)
    plans = {}
    for name in names:
        try:
            spec = machine.axis(name)
        except (KeyError, MotionCardError):
            raise MotionCardError(f"identify axes: no axis {name!r} (the machine has "
                                  f"{', '.join(machine.axis_names)})") from None
        lim = spec.limits
        if lim.travel_mm is None:
            raise MotionCardError(f"{machine.source}: axes.{name}.limits.travel_mm is not set: identify needs the "
                                  "usable travel of every axis it moves (it keeps within +- travel/2 of its start)")
        plans[name] = plan_excitation(machine.period_s, lim.max_velocity_mm_s, lim.max_acceleration_mm_s2,
                                      lim.travel_mm, spec.velocity_num, spec.velocity_den, seconds=seconds,
                                      band_hz=band_hz, amplitude_mm_s=amplitude_mm_s, speeds_mm_s=speeds_mm_s)
    return plans


def run_identification(machine: Machine, plans: dict[str, ExcitationPlan], choice: BusChoice, mode: Mode,
                       log_path: Path, stop: Callable[[], bool], attach: bool = False,
                       loop_hz: float = DEFAULT_LOOP_HZ, realtime: RealtimeSettings = RealtimeSettings(),
                       emulator_cpu: int | None = None, emulator_args: list[str] | None = None,
                       live=None) -> RunOutcome:
    """Run the identification experiment of ``plans`` on ``machine`` (over ``choice``'s bus, in
    ``mode``, logged to ``log_path``) and return its outcome; the rest as for ``motioncard run``.
    """
    trajectory = identification_trajectory(machine, plans)
    controller = IdentificationController(machine, loop_hz)
    spec = RunSpec(case=Case.A, trajectory=trajectory, mode=mode, log_path=log_path, attach=attach,
                   label=trajectory.description, realtime=realtime, emulator_cpu=emulator_cpu,
                   emulator_args=list(emulator_args or []), live=live)
    info = {"kind": "identify", "case": "identify", "label": spec.label, "loop_hz": repr(loop_hz)}
    return run_case(spec, machine, {}, choice, stop, info, controller=controller)
