"""Change fields of a machine by their dotted path in the machine file, validated as the file is.

``with_overrides(machine, {"design.dob.lpf_order": 3}, source="--dob-order 3")`` is the machine the
file would give if it said ``lpf_order = 3`` in ``[design.dob]``: the value goes into the parsed TOML
and the whole machine is validated again by ``machine_from_data``, the one validator. A command-line
flag, a sweep key and the file itself therefore accept exactly the same values, and a bad value is
one error line that names where it came from, the field, the value and what is allowed.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from typing import Any, Mapping

from machine.errors import MachineError
from machine.model import Machine, load_toml, machine_from_data


def with_overrides(machine: Machine, overrides: Mapping[str, Any], source: str | None = None) -> Machine:
    """``machine`` with each dotted-path field of ``overrides`` set, in order; ``source`` (default: the
    machine's own) starts every error message. A path that names no field is an error too."""
    if not overrides:
        return machine
    data = load_toml(machine.text, machine.source)
    for path, value in machine.overrides:
        _set(data, path, value, machine.source)
    where = source or machine.source
    for path, value in overrides.items():
        _set(data, path, value, where)
    changed = machine_from_data(data, where, machine.text)
    return replace(changed, source=machine.source, overrides=machine.overrides + tuple(overrides.items()))


def _set(data: dict, path: str, value: Any, source: str) -> None:
    keys = path.split(".")
    if not path or any(not k for k in keys):
        raise MachineError(f"{source}: {path!r} is not a dotted field path (e.g. design.dob.lpf_order)")
    table = data
    for i, key in enumerate(keys[:-1]):
        nxt = table.setdefault(key, {})          # a table the file leaves to its defaults
        if not isinstance(nxt, dict):
            raise MachineError(f"{source}: {'.'.join(keys[:i + 1])} is a value, not a table: cannot set {path}")
        table = nxt
    table[keys[-1]] = copy.deepcopy(value)


def effective_text(machine: Machine) -> str:
    """The machine file's text with the machine's overrides written in (comments kept): what a log
    records and an emulator process loads, so that both describe this very machine."""
    if not machine.overrides:
        return machine.text
    from machine.toml_edit import edited_text
    return edited_text(machine.text, dict(machine.overrides), machine.source)
