"""Card backends from other packages: the entry point group ``motioncard.backends``.

The built-in card is ``can``: the CANopen nodes on a python-can bus (the emulator's, or real ones),
with the bus, the emulator process and the SDO configuration that ``motioncard run`` arranges. A card
that is not on CAN (a PCI card with a vendor library, an EtherCAT terminal behind another stack, a
simulator) is a ``CardBackend`` subclass (driver/card/backend.py: the hooks and their timing) in a
package of its own, which names a factory in its ``pyproject.toml``::

    [project.entry-points."motioncard.backends"]
    my-card = "my_package.backend:open_card"

``open_card(machine, *, clock, realtime)`` gets the ``Machine`` (its axes, period, converters and
encoders), the clock the run measures time with (seconds, monotonic) and whether the run is paced
in real time or in lockstep; it returns the backend with one node id per axis, in the machine's
order, its outputs dead until ``start``. ``motioncard run --backend my-card`` then runs it through
the same scheduler, controller, recorder and log as the CAN card (``motioncard backends`` lists what
is installed). A plug-in that fails to import, raises, or returns anything but such a backend is one
error line naming the plug-in and the problem; the built-in card is not affected.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from typing import Callable

from driver.card.backend import CardBackend
from machine.errors import MotionCardError, PluginError
from machine.model import Machine

GROUP = "motioncard.backends"
BUILT_IN = "can"


@dataclass(frozen=True)
class BackendPlugin:
    """One installed backend plug-in: its name, the factory it names, the distribution it comes from."""
    name: str
    target: str                     # "module:attribute"
    distribution: str               # the installed package that declares it, or "?" when unknown
    version: str

    @property
    def label(self) -> str:
        """One line naming the backend, its target and the distribution it came from."""
        return f"{self.name} ({self.target}, from {self.distribution} {self.version})"

    def metadata(self) -> dict[str, str]:
        """What a run's log records of the backend."""
        return {"name": self.name, "target": self.target, "distribution": self.distribution, "version": self.version}


def backend_plugins() -> dict[str, BackendPlugin]:
    """The installed plug-ins by name (one entry per name: the first one Python's metadata lists). A
    plug-in named like the built-in card is left out: ``shadowing`` says which."""
    found: dict[str, BackendPlugin] = {}
    for ep in metadata.entry_points(group=GROUP):
        dist = getattr(ep, "dist", None)
        plugin = BackendPlugin(ep.name, ep.value, dist.name if dist else "?", dist.version if dist else "?")
        if ep.name != BUILT_IN:
            found.setdefault(ep.name, plugin)
    return found


def shadowing() -> list[str]:
    """One line for each plug-in that tries to take the built-in card's name."""
    return [f"backend plug-in {ep.value!r} is named {BUILT_IN!r}, the built-in CAN card's name: it is ignored"
            for ep in metadata.entry_points(group=GROUP) if ep.name == BUILT_IN]


def known_backends() -> str:
    """The backends ``--backend`` accepts, in one line: the built-in one and every installed plug-in."""
    names = [BUILT_IN] + sorted(backend_plugins())
    return ", ".join(names)


def find_backend(name: str) -> BackendPlugin:
    """The plug-in called ``name``; a name that is neither it nor the built-in is one line with the
    known ones."""
    plugins = backend_plugins()
    if name not in plugins:
        raise MotionCardError(f"backend {name!r} is not installed: known are {known_backends()} (a plug-in "
                              f"declares an entry point in the group {GROUP!r})")
    return plugins[name]


def open_backend(plugin: BackendPlugin, machine: Machine, *, clock: Callable[[], float],
                 realtime: bool) -> CardBackend:
    """Load ``plugin``'s factory and open its card for ``machine``; every way it can fail is one line."""
    ep = next((e for e in metadata.entry_points(group=GROUP) if e.name == plugin.name and e.value == plugin.target),
              None)
    if ep is None:
        raise PluginError(f"backend plug-in {plugin.label}: its entry point is gone")
    try:
        factory = ep.load()
    except Exception as exc:            # a plug-in's import error of any kind: say which plug-in
        raise PluginError(f"backend plug-in {plugin.label} failed to import: {type(exc).__name__}: {exc}") from None
    if not callable(factory):
        raise PluginError(f"backend plug-in {plugin.label}: {plugin.target} is a value of type {type(factory).__name__}, "
                              "not a factory open_card(machine, *, clock, realtime)")
    try:
        backend = factory(machine, clock=clock, realtime=realtime)
    except MotionCardError as exc:
        raise PluginError(f"backend plug-in {plugin.name}: {exc}") from None
    except Exception as exc:            # the plug-in's own failure to open its card
        raise PluginError(f"backend plug-in {plugin.label} could not open its card: "
                              f"{type(exc).__name__}: {exc}") from None
    if not isinstance(backend, CardBackend):
        raise PluginError(f"backend plug-in {plugin.label} returned a value of type {type(backend).__name__}, not a CardBackend "
                              "(driver/card/backend.py)")
    if len(backend.node_ids) != len(machine.axes):
        raise PluginError(f"backend plug-in {plugin.name} opened {len(backend.node_ids)} axes for the machine's "
                              f"{len(machine.axes)} ({', '.join(machine.axis_names)}): one per axis, in that order")
    return backend
