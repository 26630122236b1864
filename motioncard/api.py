"""The names a user of motioncard imports, in one place.

``from motioncard.api import load_machine, design_machine, MotionCard, Scheduler`` instead of the
modules they live in (which may move between releases; these names stay). Every name here has a
docstring, checked by ``tests/motioncard/test_api.py``, and is in the manual's API reference.

* the machine: ``load_machine``, ``parse_machine``, ``packaged_machines``, ``Machine``, ``AxisSpec``,
  ``Profile`` (an axis's device profile)
* the design: ``design_machine``, ``MachineDesign``, ``build_document``, ``load_document``,
  ``validate_document``
* the control cases: ``Case`` (the registry: ``Case.A``, ``Case("CCF")``, plug-ins), ``ControlCase``,
  ``CasePlugin``; the paper's Table I: ``TABLE_I`` keyed by (feed, ``PaperCase``), ``TableICell``,
  ``table_i``
* the card and its backends: ``MotionCard``, ``CardBackend``, ``CanBackend``, ``Cia402Backend``,
  ``IoBackend``, ``SteppedBackend``; the bus: ``choose_bus``, ``BusChoice``
* the control loop: ``Controller``, ``Scheduler``, ``SchedulerConfig``, ``RunResult``, ``RunStatus``
* the emulator: ``Emulator``, ``DirectAxes`` (the pure simulation's axes)
* the batch simulator: ``BatchSimulator``, ``BatchResult``
* logs: ``read_log``, ``LogContents``, ``LogError``
* errors: ``MotionCardError`` (every error the project raises; a bad argument is this class itself)
  and its families ``MachineError``, ``DesignError``, ``BusError`` / ``BusInitializationError``,
  ``DeviceError``, ``PluginError``, ``RunError``
"""

from __future__ import annotations

from design.document import build_document, load_document, validate_document
from design.machine_design import MachineDesign, design_machine
from driver.bus.config import BusChoice, choose_bus
from driver.card.backend import CardBackend
from driver.card.can_backend import CanBackend
from driver.card.cia402_backend import Cia402Backend
from driver.card.io_backend import IoBackend
from driver.card.motion_card import MotionCard
from driver.card.stepped_backend import SteppedBackend
from driver.control.cases import Case, CasePlugin, ControlCase
from driver.control.controller import Controller
from driver.control.scheduler import RunResult, RunStatus, Scheduler, SchedulerConfig
from driver.recording.reader import LogContents, LogError, read_log
from emulator.direct import DirectAxes
from emulator.server import Emulator
from machine.errors import (
    BusError,
    BusInitializationError,
    DesignError,
    DeviceError,
    MachineError,
    MotionCardError,
    PluginError,
    RunError,
)
from machine.paper import TABLE_I, PaperCase, TableICell, table_i
from machine.model import AxisSpec, Machine, Profile, load_machine, packaged_machines, parse_machine
from machine.version import __version__
from motioncard.simulation.batch import BatchResult, BatchSimulator

__all__ = [
    "__version__",
    "load_machine", "parse_machine", "packaged_machines", "Machine", "AxisSpec", "Profile",
    "design_machine", "MachineDesign", "build_document", "load_document", "validate_document",
    "Case", "ControlCase", "CasePlugin", "TABLE_I", "PaperCase", "TableICell", "table_i",
    "MotionCard", "CardBackend", "CanBackend", "Cia402Backend", "IoBackend", "SteppedBackend",
    "choose_bus", "BusChoice",
    "Controller", "Scheduler", "SchedulerConfig", "RunResult", "RunStatus",
    "Emulator", "DirectAxes",
    "BatchSimulator", "BatchResult",
    "read_log", "LogContents", "LogError",
    "MotionCardError", "MachineError", "DesignError", "BusError", "BusInitializationError", "DeviceError",
    "PluginError", "RunError",
]
