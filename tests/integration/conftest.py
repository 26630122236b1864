"""Integration rigs: the emulator as a real subprocess, the driver in the test, on a real bus.

Parametrized over the local inter-process bus and socketcan ``vcan0``; the socketcan cases skip with
the reason where the kernel has no SocketCAN or no vcan0 (CI runs them inside ../shared/tools/vcan-vm).
Everything runs lockstep with generous timeouts: inside the VM code runs ~15x slower.
"""

from __future__ import annotations

import os
import secrets
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from driver.bus.config import socketcan_available
from driver.card.can_backend import CanBackend
from driver.card.motion_card import MotionCard
from driver.protocol.ids import NmtState
from machine.model import load_machine

START_TIMEOUT_S = float(os.environ.get("MOTIONCARD_TEST_START_TIMEOUT_S", "90"))
CYCLE_TIMEOUT_S = 2.0
BUS_KINDS = ["local", pytest.param("socketcan", marks=pytest.mark.vcan)]
# A test whose socketcan variant would prove nothing of SocketCAN that another vcan test does not: its
# logic is the same over any bus, and in the vcan guest (qemu TCG, ~15-25x slower) every process start
# costs 20-80 s, so such variants made the vcan part of CI longer than the rest of it (two guests, 36 and
# 43 min, on 2026-12-21). The vcan tests that stay prove SocketCAN itself: the bus choice, NMT and the
# PDO cycle, raw malformed frames, the design loop over vcan0, python-canopen as master (SDO, BaseNode402),
# a third-party LocalNode drive run by `motioncard run`, and can-utils playing an exported log.
local_bus_only = pytest.mark.parametrize("bus_kind", ["local"])


def bus_params(kind: str, tmp_path: Path) -> dict:
    if kind == "socketcan":
        if not socketcan_available("vcan0"):
            pytest.skip("no SocketCAN vcan0 on this kernel (run inside ../shared/tools/vcan-vm)")
        return {"interface": "socketcan", "channel": "vcan0"}
    return {"interface": "local", "channel": "it" + secrets.token_hex(3)}


@pytest.fixture(params=BUS_KINDS)
def bus_kind(request):
    return request.param


@pytest.fixture
def bus_config(bus_kind, tmp_path, monkeypatch):
    monkeypatch.setenv("MOTIONCARD_LOCALBUS_DIR", str(tmp_path / "lb"))
    return bus_params(bus_kind, tmp_path)


class EmulatorProcess:
    def __init__(self, bus_config: dict, *extra: str, machine: str | None = None):
        cmd = [sys.executable, "-m", "motioncard.cli", "emulate", "-i", bus_config["interface"],
               "-c", bus_config["channel"], *extra]
        if machine:
            cmd += ["--machine", machine]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def terminate(self, timeout: float = 30.0) -> tuple[int, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            _, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        return self.proc.returncode, err

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait()


class Session:
    """Driver side: bus + CanBackend + MotionCard, and the emulator process."""

    def __init__(self, bus_config: dict, *emulator_args: str, machine_path: str | None = None,
                 exact: bool = False):
        self.machine = load_machine(machine_path)
        self.bus = can.Bus(**bus_config)          # opened first: it sees the boot-up messages
        self.backend = CanBackend(self.bus, [a.node_id for a in self.machine.axes], exact_positions=exact,
                                  heartbeat_timeout_s=5.0)
        self.card = MotionCard(self.backend, self.machine)
        # a test paces the cycles itself, with pauses of its own (slower still in the vcan VM): a SYNC
        # gap is not a dead controller here, as in the runner's lockstep mode; tests may override it
        self.emulator = EmulatorProcess(bus_config, "--sync-timeout-ms", "10000", *emulator_args,
                                        machine=machine_path)
        deadline = time.monotonic() + START_TIMEOUT_S
        while not all(n.state is not None for n in self.backend.nodes):
            if time.monotonic() > deadline or self.emulator.proc.poll() is not None:
                out = self.emulator.terminate(5)[1]
                self.bus.shutdown()
                raise AssertionError(f"emulator did not come up: {out}")
            self.card.service(0.1)

    def start(self) -> None:
        self.card.start()
        assert self.card.wait_for_state(NmtState.OPERATIONAL, 30.0)
        self.card.rehome()

    def cycle(self, codes=None):
        self.card.sync()
        status = self.card.read_feedback(CYCLE_TIMEOUT_S)
        for i in range(len(self.machine.axes)):
            self.card.write_code(i, 0 if codes is None else int(codes[i]))
        return status

    def close(self) -> tuple[int, str]:
        try:
            return self.emulator.terminate()
        finally:
            self.bus.shutdown()


@pytest.fixture
def session_factory(bus_config):
    sessions = []

    def make(*emulator_args, **kw):
        s = Session(bus_config, *emulator_args, **kw)
        sessions.append(s)
        return s
    yield make
    for s in sessions:
        if s.emulator.proc.poll() is None:
            s.close()
        else:
            s.bus.shutdown()


def add_base_node_402s(network, eds: str, slow_s: float, node_ids=(1, 2)) -> list:
    """python canopen's BaseNode402 for each node id on ``network``, every wait of the library widened
    to ``slow_s`` (vcan-vm is a slow qemu guest), each waited for by its heartbeat."""
    from canopen.profiles.p402 import BaseNode402
    nodes = []
    for n in node_ids:
        node = BaseNode402(n, eds)
        network.add_node(node)
        node.sdo.RESPONSE_TIMEOUT = slow_s
        for name in ("TIMEOUT_SWITCH_OP_MODE", "TIMEOUT_SWITCH_STATE_FINAL", "TIMEOUT_SWITCH_STATE_SINGLE",
                     "TIMEOUT_CHECK_TPDO"):
            setattr(node, name, slow_s)
        node.nmt.wait_for_heartbeat(START_TIMEOUT_S)   # the emulator starts slowly in the guest
        nodes.append(node)
    return nodes



REPO = Path(__file__).resolve().parents[2]


def start_standin(module: str, bus_config: dict, *args: str) -> tuple[subprocess.Popen, dict]:
    """``python -m tests.integration.MODULE -i .. -c .. ARGS`` (a third-party device stand-in), once
    it says "ready"; with the environment a motioncard process beside it needs (the repository on
    PYTHONPATH)."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", f"tests.integration.{module}", "-i", bus_config["interface"],
                             "-c", bus_config["channel"], *args], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + START_TIMEOUT_S
    line = proc.stderr.readline()
    assert line.strip() == "ready" or time.monotonic() > deadline, line + proc.stderr.read()
    return proc, env
