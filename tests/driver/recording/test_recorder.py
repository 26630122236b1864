"""MCAP logging: content, schemas, ticks and SYNC counters, determinism, unfinished files."""

import json
import os
import random

import jsonschema
import pytest
from mcap.reader import make_reader

from driver.recording import schema as logschema
from driver.recording.reader import LogError, read_log
from driver.recording.recorder import Recorder
from tests.helpers import Rig, run_scheduler


def record(path, case="C", feed=5000.0, turns=0.2, machine=None, **kw):
    rig = Rig(machine)
    from driver.motion.trajectory import circle_test
    traj = circle_test(rig.machine, 30.0, feed, turns=turns)
    rec = Recorder(path, list(rig.machine.axis_names), {"run": {"case": case}, "machine": {"name": "test"}},
                   traj, clock=rig.clock, channel="loopback", **kw)
    rec.start()
    rec.attach_backend(rig.backend)
    _, sched, result, _ = run_scheduler(rig=rig, case=case, feed=feed, trajectory=traj, sink=rec)
    stats = rec.close()
    return result, stats


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    result, stats = record(path)
    return path, result, stats


def test_writer_finished_the_file(log):
    path, result, stats = log
    assert stats["finished"] == 1 and stats["writer_exit"] == 0
    assert stats["lost_ticks"] == 0 and stats["lost_frames"] == 0
    c = read_log(path)
    assert c.recovery.complete


@pytest.mark.slow
def test_every_channel_has_a_registered_jsonschema_and_every_message_validates(log):
    path, _, _ = log
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert {ch.topic for ch in summary.channels.values()} == set(logschema.topics(["x", "y"]))
        validators = {}
        for sid, schema in summary.schemas.items():
            assert schema.encoding == "jsonschema" and schema.name in logschema.SCHEMAS
            validators[sid] = jsonschema.Draft202012Validator(json.loads(schema.data))
        counts = {}
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json"
            validators[channel.schema_id].validate(json.loads(message.data))
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert len(logschema.topics(["x", "y"])) == 6
    assert all(counts.get(t, 0) > 0 for t in logschema.topics(["x", "y"]))


def test_every_tick_is_present_and_the_sync_counter_has_no_gaps(log):
    path, result, _ = log
    c = read_log(path)
    for topic in ("/axis/x", "/axis/y", "/timing", "/path"):
        msgs = c.decoded(topic)
        assert [m["tick"] for m in msgs] == list(range(result.ticks))
    syncs = [m["sync"] for m in c.decoded("/timing")]
    for a, b in zip(syncs, syncs[1:]):
        assert b == (1 if a == 240 else a + 1)
    assert {m["id"] for m in c.decoded("/can")} >= {0x080, 0x181, 0x182, 0x201, 0x202}
    dirs = {(m["id"], m["direction"]) for m in c.decoded("/can")}
    assert (0x080, "tx") in dirs and (0x181, "rx") in dirs


def test_times_are_ns_and_ordered(log):
    path, _, _ = log
    c = read_log(path)
    msgs = c.topic("/timing")
    assert all(m.log_time_ns >= m.publish_time_ns for m in msgs)
    assert all(b.publish_time_ns > a.publish_time_ns for a, b in zip(msgs, msgs[1:]))


def test_metadata_and_events(log):
    path, _, _ = log
    c = read_log(path)
    assert c.metadata["run"] == {"case": "C"}
    events = c.decoded("/events")
    assert any("OPERATIONAL" in e["message"] for e in events)
    assert any(e["name"] == "run" and e["message"].startswith("completed") for e in events)


@pytest.mark.slow
def test_two_lockstep_runs_log_identical_signals(tmp_path):
    record(tmp_path / "a.mcap", turns=0.1)
    record(tmp_path / "b.mcap", turns=0.1)
    a, b = read_log(tmp_path / "a.mcap"), read_log(tmp_path / "b.mcap")
    for topic in ("/axis/x", "/axis/y", "/path"):
        assert [m.data for m in a.topic(topic)] == [m.data for m in b.topic(topic)]


def test_truncated_file_recovers_complete_chunks_and_reports_the_loss(tmp_path, log):
    path, result, _ = log
    data = path.read_bytes()
    full = read_log(path)
    rng = random.Random(7)
    for cut in sorted(rng.sample(range(64, len(data) - 64), 12)):
        p = tmp_path / f"cut{cut}.mcap"
        p.write_bytes(data[:cut])
        c = read_log(p)
        assert not c.recovery.complete
        assert c.recovery.bytes_read <= cut and "unfinished" in c.recovery.describe()
        ticks = [m["tick"] for m in c.decoded("/timing")]
        assert ticks == list(range(len(ticks)))                 # a prefix, nothing invented
        assert len(c.topic("/timing")) <= len(full.topic("/timing"))


def test_garbage_is_a_clear_error_and_never_hangs(tmp_path):
    p = tmp_path / "junk.mcap"
    p.write_bytes(os.urandom(5000))
    with pytest.raises(LogError, match="not an MCAP file"):
        read_log(p)
    p.write_bytes(b"")
    with pytest.raises(LogError, match="not an MCAP file"):
        read_log(p)
    with pytest.raises(LogError, match="cannot read"):
        read_log(tmp_path / "missing.mcap")


def test_corrupt_middle_stops_at_the_damage(tmp_path, log):
    path, _, _ = log
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:                                # the chunk that holds the middle of the file
        chunks = make_reader(f).get_summary().chunk_indexes
    mid = len(data) // 2
    chunk = next((c for c in chunks if c.chunk_start_offset <= mid < c.chunk_start_offset + c.chunk_length), chunks[0])
    start = chunk.chunk_start_offset + chunk.chunk_length - chunk.compressed_size   # its compressed records
    data[start:start + 200] = random.Random(9).randbytes(200)  # the zstd frame header goes: the chunk is lost
    p = tmp_path / "corrupt.mcap"
    p.write_bytes(bytes(data))
    c = read_log(p)                                            # no exception, no hang
    assert len(c.topic("/timing")) < len(read_log(path).topic("/timing"))


def test_recorder_hand_off_never_blocks_when_the_writer_lags(tmp_path):
    """A tiny ring overruns; the run still completes and the loss is counted, not waited for."""
    result, stats = record(tmp_path / "small.mcap", turns=0.2, tick_capacity=16, frame_capacity=64,
                           flush_interval_s=0.5)
    assert result.status.value == "completed"
    assert stats["lost_ticks"] + stats["lost_frames"] > 0


def _stopped(pid: int) -> bool:
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0] == "T"


def test_the_hand_off_never_waits_for_a_writer_that_does_not_read(tmp_path):
    """The writer is stopped (SIGSTOP) for the whole run: the loop still completes, the rings keep the
    newest records and the overrun is counted exactly."""
    import signal
    import time

    from driver.motion.trajectory import circle_test
    rig = Rig()
    traj = circle_test(rig.machine, 30.0, 5000.0, turns=0.2)
    path = tmp_path / "stopped.mcap"
    rec = Recorder(path, list(rig.machine.axis_names), {"run": {"case": "C"}}, traj, clock=rig.clock,
                   tick_capacity=64, frame_capacity=256)
    rec.start()
    rec.attach_backend(rig.backend)
    os.kill(rec.pid, signal.SIGSTOP)
    try:
        while not _stopped(rec.pid):
            time.sleep(0.001)
        _, _, result, _ = run_scheduler(rig=rig, case="C", trajectory=traj, sink=rec)
    finally:
        os.kill(rec.pid, signal.SIGCONT)
    stats = rec.close()
    assert result.status.value == "completed" and result.ticks > 64
    assert stats["lost_ticks"] == result.ticks - 64 and stats["lost_frames"] > 0
    c = read_log(path)
    assert [m.json()["tick"] for m in c.topic("/timing")] == list(range(result.ticks - 64, result.ticks))
    assert len(c.topic("/can")) == 256


@pytest.mark.slow
def test_the_logged_contour_error_of_a_program_is_the_distance_of_each_tick_to_its_path(tmp_path):
    """The writer searches the path once per drained batch of ticks; each tick's value must be what a
    search for that tick alone gives, in the trajectory's frame, and NaN nowhere on the path."""
    import numpy as np

    from driver.motion.gcode import gcode_text_trajectory
    rig = Rig(None)
    traj = gcode_text_trajectory(rig.machine, "G21 G64 P0.02\nG1 X20 F3000\nG3 X30 Y10 R10\nG1 Y20\nM2", "p.ngc")
    path = tmp_path / "program.mcap"
    rec = Recorder(path, list(rig.machine.axis_names), {"run": {"case": "C"}, "machine": {"name": "test"}},
                   traj, clock=rig.clock, channel="loopback")
    rec.start()
    rec.attach_backend(rig.backend)
    run_scheduler(rig=rig, case="C", trajectory=traj, sink=rec)
    rec.close()
    c = read_log(path)
    logged = c.decoded("/path")
    x, y = ([m["position_mm"] for m in c.decoded(f"/axis/{a}")] for a in "xy")
    ticks = [m["tick"] for m in logged]
    assert ticks == list(range(len(ticks))) and len(ticks) == traj.ticks
    for k in range(0, len(ticks), 7):
        alone = traj.contour_error_mm(np.array([[x[k], y[k]]]), np.array([k]))[0]
        assert logged[k]["contour_error_mm"] == alone, k
    errors = np.array([m["contour_error_mm"] for m in logged])
    assert np.isfinite(errors).all() and 0 < errors.max() < 0.05
