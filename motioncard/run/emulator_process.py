"""Starting and stopping ``motioncard emulate`` as a separate process for a run."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from driver.bus.config import BusChoice
from driver.card.motion_card import MotionCard
from machine.errors import RunError


class EmulatorProcess:
    """``motioncard emulate`` as a child process on ``choice``'s bus (``machine_path``, ``extra``
    arguments), started without the controller's real-time policy and CPU.
    """
    def __init__(self, choice: BusChoice, machine_path: str | None, extra: list[str] | None = None):
        cmd = [sys.executable, "-m", "motioncard.cli", "emulate", "-q", "-i", choice.interface, "-c", choice.channel]
        if choice.config.get("bitrate"):
            cmd += ["-b", str(choice.config["bitrate"])]
        if machine_path:
            cmd += ["--machine", machine_path]
        cmd += extra or []
        self.cmd = cmd
        from driver.card.realtime import reset_inherited
        # a real-time, pinned controller must not hand its policy and CPU to the emulator
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True, preexec_fn=reset_inherited)

    def wait_ready(self, card: MotionCard, timeout_s: float) -> None:
        """Until every node has sent a heartbeat (its boot-up counts)."""
        deadline = time.monotonic() + timeout_s
        while not all(n.state is not None for n in card.backend.nodes):
            if self.proc.poll() is not None:
                err = self.proc.stderr.read() if self.proc.stderr else ""
                raise RunError(f"the emulator exited with status {self.proc.returncode}: {err.strip()[-400:]}")
            if time.monotonic() > deadline:
                self.stop()
                raise RunError(f"the emulator's nodes did not answer within {timeout_s:g} s")
            card.service(0.05)

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM, then SIGKILL after ``timeout_s``; its exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stderr:
            self.proc.stderr.close()
        return self.proc.returncode
