"""Bad input everywhere: random frames into both sides, random bytes as MCAP, broken machine files."""

import random

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from driver.protocol import codec as protocol
from driver.protocol import ids
from driver.recording.reader import LogError, read_log
from machine.errors import MachineError
from machine.model import default_machine_path, parse_machine
from tests.helpers import Rig

FRAMES = 100_000


def random_frame(rng: random.Random, last_sync: int) -> can.Message | None:
    pick = rng.random()
    if pick < 0.6:       # our identifiers, any length
        can_id = rng.choice([ids.NMT_ID, ids.SYNC_ID, 0x081, 0x082, 0x181, 0x182, 0x201, 0x202, 0x281, 0x282,
                             0x381, 0x382, 0x701, 0x702, 0x203, 0x77F])
    else:
        can_id = rng.randrange(0x800)
    data = bytes(rng.randrange(256) for _ in range(rng.randrange(9)))
    ext = rng.random() < 0.05
    kind, _ = protocol.classify(can_id)
    # a well-formed command that enables the drive for the current cycle is a legitimate order to move,
    # not bad input: leave those out (everything else must move nothing)
    if kind is protocol.FrameKind.COMMAND and not ext and len(data) == 8:
        code, control, cycle = protocol.decode_command(data)
        if control & ids.CW_ENABLE and not control & ~ids.CONTROL_WORD_KNOWN and cycle == last_sync:
            return None
    return can.Message(arbitration_id=can_id if not ext else rng.randrange(1 << 29), is_extended_id=ext,
                       data=data, is_remote_frame=rng.random() < 0.02 and not data)


def test_random_frames_into_the_emulator_never_crash_it_or_move_an_axis():
    rig = Rig()
    rig.card.start()
    rig.card.service(0.2)
    emu = rig.emulator
    before = emu.frames_in
    rng = random.Random(20130601)
    sent = 0
    while sent < FRAMES:
        msg = random_frame(rng, emu.nodes[0].last_sync)
        if msg is None:
            continue
        emu.handle(msg, rig.clock())
        sent += 1
        if sent % 1000 == 0:
            emu.poll_timers(rig.clock())
            rig.clock.advance(0.001)
    for node in emu.nodes:
        assert node.plant.position_mm == 0.0 and node.plant.velocity_mm_s == 0.0
        assert node.malformed > 1000
    assert emu.frames_in - before == FRAMES


def test_random_frames_into_the_driver_never_crash_it_or_make_it_command():
    rig = Rig()
    rig.bus.sent = []
    rng = random.Random(7)
    for _ in range(FRAMES):
        msg = random_frame(rng, 0) or can.Message(arbitration_id=0x181, data=b"\x00")
        rig.backend.dispatch(msg)
    rig.card.read_feedback(0.0)
    assert not [m for m in rig.bus.sent if protocol.classify(m.arbitration_id)[0] is protocol.FrameKind.COMMAND]
    assert rig.backend.malformed_in > 1000


@pytest.fixture(scope="module")
def real_log(tmp_path_factory):
    from tests.driver.recording.test_recorder import record
    path = tmp_path_factory.mktemp("fz") / "r.mcap"
    record(path, turns=0.05)
    return path.read_bytes()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=4096), magic=st.booleans())
def test_random_bytes_as_mcap_give_a_clear_error_or_a_partial_read(tmp_path_factory, data, magic):
    p = tmp_path_factory.mktemp("rb") / "x.mcap"
    p.write_bytes((b"\x89MCAP0\r\n" if magic else b"") + data)
    try:
        c = read_log(p)
    except LogError as exc:
        assert "\n" not in str(exc)
    else:
        assert not c.recovery.complete or c.recovery.messages >= 0


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=5))
@pytest.mark.slow
def test_truncated_and_flipped_logs_never_hang_or_crash(tmp_path_factory, real_log, cut, flips):
    data = bytearray(real_log[: max(8, int(len(real_log) * cut))])
    for where, value in flips:
        i = 8 + int((len(data) - 9) * where) if len(data) > 9 else 0
        data[i] = value
    p = tmp_path_factory.mktemp("tr") / "x.mcap"
    p.write_bytes(bytes(data))
    try:
        c = read_log(p)
    except LogError:
        return
    ticks = [m["tick"] for m in c.decoded("/timing")] if not flips else []
    assert ticks == list(range(len(ticks)))


TEXT = default_machine_path().read_text()
LINES = TEXT.splitlines()


@settings(max_examples=300, deadline=None)
@given(edits=st.lists(st.tuples(st.integers(0, len(LINES) - 1), st.sampled_from(
    ["delete", "duplicate", "nan", "string", "negative", "huge", "garbage", "empty_list"])), min_size=1, max_size=4))
def test_broken_machine_files_give_one_clear_error_line(edits):
    lines = list(LINES)
    for idx, op in edits:
        idx %= len(lines)
        line = lines[idx]
        key, eq, _ = line.partition("=")
        if op == "delete":
            lines.pop(idx)
        elif op == "duplicate":
            lines.insert(idx, line)
        elif eq and op == "nan":
            lines[idx] = f"{key}= nan"
        elif eq and op == "string":
            lines[idx] = f'{key}= "x"'
        elif eq and op == "negative":
            lines[idx] = f"{key}= -1"
        elif eq and op == "huge":
            lines[idx] = f"{key}= 1e300"
        elif eq and op == "empty_list":
            lines[idx] = f"{key}= []"
        elif op == "garbage":
            lines[idx] = line + " ]]]"
        if not lines:
            break
    try:
        parse_machine("\n".join(lines), "fuzz.toml")
    except MachineError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg.startswith("fuzz.toml")
