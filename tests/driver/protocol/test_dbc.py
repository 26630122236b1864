"""The shipped DBC file documents the codec exactly: decode captured traffic with cantools."""

import cantools
import pytest

from driver.protocol import codec as protocol
from driver.protocol import dbc
from tests.helpers import Rig, ideal


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_string(dbc.shipped_text(), database_format="dbc")


def test_shipped_file_is_the_generated_one():
    assert dbc.shipped_text() == dbc.render()


def _capture():
    """Real traffic both ways: boot-ups, NMT, SYNC, commands, feedback, exact positions, EMCY, heartbeats."""
    rig = Rig(ideal(encoder_quantization=False))
    rig.bus.sent = []
    received = []
    rig.backend.tap = lambda msg, tx: None if tx else received.append(msg)   # the backend's public frame tap
    rig.start()
    for k in range(30):
        rig.cycle([0.4 * (k % 3), -0.2])
    for _ in range(rig.machine.emulator.watchdog_misses + 2):   # trip the watchdog: EMCY 0x8250
        rig.card.sync()
        rig.card.read_feedback(0.0005)
    rig.card.fault_reset()
    rig.cycle()
    rig.card.service(0.2)
    return rig.bus.sent + received


def test_cantools_decodes_every_captured_frame_like_the_codec(db):
    frames = _capture()
    kinds = set()
    for msg in frames:
        data = bytes(msg.data)
        ours = protocol.describe(msg.arbitration_id, data)
        kinds.add(ours["kind"])
        theirs = db.decode_message(msg.arbitration_id, data, decode_choices=False)
        if ours["kind"] == "feedback":
            assert (theirs["encoder_count"], theirs["status_word"], theirs["sync_echo"],
                    theirs["consecutive_misses"]) == (ours["count"], ours["status"], ours["sync"], ours["misses"])
        elif ours["kind"] == "command":
            assert (theirs["dac_code"], theirs["control_word"], theirs["cycle"]) == (
                ours["code"], ours["control"], ours["cycle"])
        elif ours["kind"] == "position":
            assert theirs["position_mm"] == ours["position_mm"]
        elif ours["kind"] == "emcy":
            assert (theirs["error_code"], theirs["error_register"], theirs["count"]) == (
                ours["code"], ours["register"], ours["count"])
        elif ours["kind"] == "heartbeat":
            assert db.decode_message(msg.arbitration_id, data)["nmt_state"] == ours["state"]
        elif ours["kind"] == "sync":
            assert theirs["sync_counter"] == ours["counter"]
        elif ours["kind"] == "nmt":
            assert db.decode_message(msg.arbitration_id, data)["nmt_command"] == ours["command"]
        elif ours["kind"] == "counters":
            assert theirs["malformed_frames"] == ours["malformed"]
    assert kinds >= {"nmt", "sync", "command", "feedback", "position", "emcy", "heartbeat", "counters"}
