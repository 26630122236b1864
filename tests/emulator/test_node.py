"""The CANopen-style servo node on a simulated clock: NMT, watchdog, malformed frames."""

import pytest

from driver.protocol import codec as protocol
from driver.protocol import ids
from driver.protocol.ids import ControlWord, EmcyCode, NmtCommand, NmtState, StatusWord
from emulator.node import ServoNode, WatchdogState
from machine.model import load_machine
from tests.helpers import ideal


class Sent(list):
    def __call__(self, can_id, data):
        self.append((can_id, bytes(data)))

    def of(self, base, node=1):
        cid = base + node
        return [d for c, d in self if c == cid]


@pytest.fixture
def node():
    m = ideal(load_machine(), encoder_quantization=True)
    sent = Sent()
    n = ServoNode(m.axes[0], m.emulator, m.period_s, sent, seed=1)
    return n, sent


def start(n):
    n.on_nmt(protocol.encode_nmt(NmtCommand.START, 0), 0.0)


def cycle(n, k, code=1000, control=ControlWord.ENABLE, send=True, t=0.0):
    n.on_sync(protocol.encode_sync(k), t)
    if send:
        n.on_command(protocol.encode_command(code, int(control), k), t)


def test_boot_up_then_pre_operational_without_pdos(node):
    n, sent = node
    assert sent.of(ids.HEARTBEAT_BASE) == [b"\x00"]
    assert n.state is NmtState.PRE_OPERATIONAL
    n.on_sync(b"\x01", 0.0)
    assert sent.of(ids.TPDO1_BASE) == []


def test_nmt_state_machine(node):
    n, sent = node
    start(n)
    assert n.state is NmtState.OPERATIONAL
    n.on_nmt(protocol.encode_nmt(NmtCommand.STOP, 1), 0.0)
    assert n.state is NmtState.STOPPED
    n.on_nmt(protocol.encode_nmt(NmtCommand.START, 2), 0.0)          # another node: ignored
    assert n.state is NmtState.STOPPED
    n.on_nmt(protocol.encode_nmt(NmtCommand.ENTER_PRE_OPERATIONAL, 1), 0.0)
    assert n.state is NmtState.PRE_OPERATIONAL
    start(n)
    for k in range(1, 20):
        cycle(n, k)
    assert n.plant.position_mm != 0.0
    n.on_nmt(protocol.encode_nmt(NmtCommand.RESET_NODE, 0), 0.0)
    assert n.state is NmtState.PRE_OPERATIONAL and n.plant.position_mm == 0.0
    assert sent.of(ids.HEARTBEAT_BASE).count(b"\x00") == 2           # boot-up again


def test_feedback_echoes_sync_and_applies_previous_cycle_command(node):
    n, sent = node
    start(n)
    cycle(n, 1, code=2000)
    fb = protocol.decode_feedback(sent.of(ids.TPDO1_BASE)[-1])
    assert fb[2] == 1 and fb[0] == 0                                  # p_1: the command has not acted yet
    cycle(n, 2, code=2000)
    fb = protocol.decode_feedback(sent.of(ids.TPDO1_BASE)[-1])
    assert fb[2] == 2 and fb[1] & StatusWord.ENABLED


def test_late_command_is_not_applied_and_counts_a_miss(node):
    n, sent = node
    start(n)
    cycle(n, 1)
    n.on_sync(protocol.encode_sync(2), 0.0)
    n.on_command(protocol.encode_command(9999, int(ControlWord.ENABLE), 1), 0.0)   # names cycle 1: too late
    assert n.code == 1000
    n.on_sync(protocol.encode_sync(3), 0.0)
    status = protocol.decode_feedback(sent.of(ids.TPDO1_BASE)[-1])[1]
    assert status & StatusWord.COMMAND_HELD and n.missed_total == 1


def test_watchdog_trips_ramps_to_zero_latches_and_resets(node):
    n, sent = node
    start(n)
    for k in range(1, 50):
        cycle(n, k, code=3000)
    misses = n.settings.watchdog_misses
    for k in range(50, 50 + misses):           # SYNC 50 still finds the command of cycle 49
        cycle(n, k, send=False)
    assert n.watchdog is WatchdogState.ARMED and n.consecutive_misses == misses - 1
    cycle(n, 50 + misses, send=False)
    assert n.watchdog is WatchdogState.TRIPPED
    emcy = protocol.decode_emcy(sent.of(ids.EMCY_BASE)[-1])
    assert emcy[0] == EmcyCode.RPDO_TIMEOUT and emcy[2] == misses
    ramp = [n.plant.command_mm_s]
    for k in range(60, 60 + n.ramp_cycles + 5):
        cycle(n, k, code=3000)                  # refused while faulted
        ramp.append(n.plant.command_mm_s)
    assert ramp[-1] == 0.0 and all(a >= b for a, b in zip(ramp, ramp[1:]))
    assert protocol.decode_feedback(sent.of(ids.TPDO1_BASE)[-1])[1] & StatusWord.FAULT
    # fault reset (rising edge) clears it; the reset frame itself moves nothing
    cycle(n, 90, code=3000, control=ControlWord.FAULT_RESET)
    assert n.watchdog is WatchdogState.DISARMED and n.code == 0
    assert protocol.decode_emcy(sent.of(ids.EMCY_BASE)[-1])[0] == EmcyCode.NO_ERROR
    cycle(n, 91, code=3000)
    cycle(n, 92, code=3000)
    assert n.plant.command_mm_s > 0 and n.watchdog is WatchdogState.ARMED


@pytest.mark.parametrize("handler,data", [
    ("on_command", b"\x01\x02\x03"), ("on_command", bytes(9)),
    ("on_command", protocol.encode_command(100, 0x4000, 1)),      # unknown control bit
    ("on_nmt", b"\x01"), ("on_nmt", b"\x55\x00"),                 # wrong length, unknown NMT command
    ("on_sync", b"\x01\x02")])
def test_malformed_frames_are_counted_and_move_nothing(node, handler, data):
    n, sent = node
    start(n)
    getattr(n, handler)(data, 0.0)
    for k in range(1, 10):
        n.on_sync(protocol.encode_sync(k), 0.0)
    assert n.malformed == 1
    assert n.plant.position_mm == 0.0 and n.state is NmtState.OPERATIONAL
    assert len(sent.of(ids.EMCY_BASE)) == 1
    assert protocol.decode_feedback(sent.of(ids.TPDO1_BASE)[0])[1] & StatusWord.MALFORMED_SEEN


def test_malformed_emcy_is_rate_limited(node):
    n, sent = node
    for i in range(1000):
        n.on_command(b"\x00", i * 1e-4)          # 1000 bad frames in 0.1 s
    assert n.malformed == 1000
    assert len(sent.of(ids.EMCY_BASE)) <= 2


def test_heartbeat_carries_state_and_counters(node):
    n, sent = node
    start(n)
    n.heartbeat()
    assert sent.of(ids.HEARTBEAT_BASE)[-1] == b"\x05"
    assert protocol.decode_counters(sent.of(ids.TPDO3_BASE)[-1])[4] == NmtState.OPERATIONAL


def test_shutdown_zeroes_output_and_says_stopped(node):
    n, sent = node
    start(n)
    for k in range(1, 10):
        cycle(n, k, code=4000)
    n.shutdown()
    assert n.code == 0 and not n.enabled and sent.of(ids.HEARTBEAT_BASE)[-1] == b"\x04"
