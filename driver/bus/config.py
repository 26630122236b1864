"""Choosing and opening the bus, following python-can's conventions.

Flags are python-can's own (``can.cli.add_bus_arguments``: ``-i/--interface``, ``-c/--channel``,
``-b/--bitrate``, ``--fd``, ``--bus-kwargs`` ...). What the flags leave open comes from python-can's
configuration sources, in its order: ``can.rc``, ``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_BITRATE``/
``CAN_CONFIG``, then ``~/.canrc`` and the other config files. When nothing anywhere names an
interface, motioncard uses socketcan ``vcan0`` if this kernel has SocketCAN and ``vcan0`` exists,
else its local inter-process bus (``local``, channel ``mc0``), and says which.
"""

from __future__ import annotations

import argparse
import os
import socket
from dataclasses import dataclass
from typing import Any

import can
import can.cli
import can.util

from driver.bus.local import DEFAULT_CHANNEL as LOCAL_DEFAULT_CHANNEL
from machine.errors import BusInitializationError

VCAN = "vcan0"
NAMESPACE_KEYS = ("channel", "interface", "bitrate", "fd", "data_bitrate", "can_filters", "timing")


def add_bus_args(parser: argparse.ArgumentParser) -> None:
    """Add python-can's bus options (``-i``, ``-c``, ``-b``, ``--bus-kwargs``) to ``parser``, as
    python-can's own command-line tools have them.
    """
    can.cli.add_bus_arguments(parser, group_title="bus arguments (python-can conventions; default: "
                                                  "vcan0 if present, else the local bus)")


def socketcan_available(channel: str = VCAN) -> bool:
    """True when the kernel has SocketCAN and the interface ``channel`` exists."""
    if not hasattr(socket, "AF_CAN") or not os.path.exists(f"/sys/class/net/{channel}"):
        return False
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError:
        return False
    s.close()
    return True


def _configured_interface(given: dict[str, Any]) -> bool:
    if given.get("interface"):
        return True
    sources = [can.rc, can.util.load_environment_config(), can.util.load_file_config()]
    return any(src.get("interface") or src.get("bustype") for src in sources)


@dataclass(frozen=True)
class BusChoice:
    """The bus a command will open, and why: python-can's keyword arguments and the rule that chose them.

    Attributes
    ----------
    config : dict[str, Any]
        The keyword arguments of can.Bus (interface, channel, ...).
    reason : str
        Which rule chose it, in words (a command-line option, CAN_INTERFACE, the python-can
        configuration, the default).
    """
    config: dict[str, Any]
    reason: str

    @property
    def interface(self) -> str:
        """The python-can interface name (``socketcan``, ``local``, ``virtual`` ...)."""
        return str(self.config.get("interface"))

    @property
    def channel(self) -> str:
        """The channel on that interface (``vcan0``, ``mc0`` ...)."""
        return str(self.config.get("channel"))

    def describe(self) -> str:
        """One line for the start-up banner: the interface, the channel and why."""
        return f"bus: interface {self.interface}, channel {self.channel} ({self.reason})"


def choose_bus(args: argparse.Namespace | None = None, **overrides: Any) -> BusChoice:
    """The bus a command uses: python-can's flags in ``args`` and ``overrides``, then python-can's
    configuration sources, then SocketCAN ``vcan0`` when present, else the local bus (the module
    docstring); a ``MotionCardError`` when the configuration names no usable interface."""
    given: dict[str, Any] = {}
    if args is not None:
        for key in NAMESPACE_KEYS:
            if key in args:
                given[key] = getattr(args, key)
        if "bus_kwargs" in args:
            given.update(args.bus_kwargs)
    given.update(overrides)
    if _configured_interface(given):
        reason = "from the command line" if given.get("interface") else "from the python-can configuration"
    elif socketcan_available(VCAN):
        given.update(interface="socketcan", channel=given.get("channel") or VCAN)
        reason = "nothing configured; SocketCAN vcan0 is present"
    else:
        given.update(interface="local", channel=given.get("channel") or LOCAL_DEFAULT_CHANNEL)
        reason = "nothing configured and no SocketCAN vcan0 here: the local inter-process bus"
    try:
        config = dict(can.util.load_config(config=given))
    except (can.CanInterfaceNotImplementedError, ValueError, TypeError) as exc:
        raise BusInitializationError(f"bus configuration: {exc}") from None
    if config.get("interface") == "local" and not config.get("channel"):
        config["channel"] = LOCAL_DEFAULT_CHANNEL
    return BusChoice(config=config, reason=reason)


def open_bus(choice: BusChoice, **extra: Any) -> can.BusABC:
    """Open the bus of ``choice`` (with ``extra`` keyword arguments); a failure is a
    ``BusInitializationError`` naming interface and channel.
    """
    config = {k: v for k, v in choice.config.items() if v is not None}
    config.update(extra)
    try:
        return can.Bus(**config)
    except (can.CanError, OSError, ValueError, TypeError, ImportError) as exc:
        raise BusInitializationError(f"cannot open bus (interface {choice.interface}, channel {choice.channel}): {exc}") from None
