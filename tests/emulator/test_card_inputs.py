"""The card profile's machine inputs: the limit and home switches and the encoder's index latch, in
0x2015-0x2017 and in TPDO4 once a master enables it by SDO (the default PDOs stay the card layout,
so no log or DBC message of before changes); the frame decoded by cantools with the shipped DBC
gives what the codec gives."""

import struct

import cantools
import pytest

from driver.protocol import codec, dbc, ids
from driver.protocol.dictionary import dictionary
from driver.protocol.ids import NmtCommand
from emulator.node import ServoNode
from emulator.sdo import SdoResponder
from machine.model import load_machine
from machine.overrides import with_overrides
from tests.emulator.test_node import Sent
from tests.helpers import ideal

M = ideal(with_overrides(load_machine(), {"axes.x.emulator.positive_limit_mm": 3.0,
                                          "axes.x.emulator.home_switch_mm": 2.0,
                                          "axes.x.emulator.home_switch_side": "positive"}),
          encoder_quantization=True)
AXIS = M.axes[0]
INPUTS_ID = ids.TPDO4_BASE + 1


def card(enable_tpdo4: bool):
    sent = Sent()
    od = dictionary(M, "x", node_id=1)
    node = ServoNode(AXIS, M.emulator, M.period_s, sent, seed=1, dictionary=od)
    sdo = SdoResponder(node, od, sent)
    if enable_tpdo4:
        request = struct.pack("<BHB", 0x23, 0x1803, 1) + struct.pack("<I", INPUTS_ID)
        sdo.on_request(request, 0.0)
        assert sent[-1][1][0] == 0x60, "TPDO4 enabled"
    node.on_nmt(codec.encode_nmt(NmtCommand.START, 1), 0.0)
    return node, sent


def drive(node, volts, syncs, counter=0):
    code = int(volts / AXIS.dac.lsb_v)
    for _ in range(syncs):
        node.on_command(codec.encode_command(code, ids.CW_ENABLE, node.last_sync), 0.0)
        counter = ids.next_sync_counter(counter)
        node.on_sync(bytes([counter]), 0.0)
    return counter


def test_the_card_reports_switches_and_latches_the_index_pulse_in_tpdo4():
    node, sent = card(enable_tpdo4=True)
    drive(node, 0.4, 600)                                     # 10 mm/s for 0.6 s: over 1.25 mm, the home edge, the limit
    frames = [codec.decode_inputs(d) for c, d in sent if c == INPUTS_ID]
    feedback = [codec.decode_feedback(d) for c, d in sent if c == ids.TPDO1_BASE + 1]
    assert len(frames) == len(feedback) == 600                # every SYNC, beside the unchanged feedback
    assert all(f[3] == fb[2] for f, fb in zip(frames, feedback))    # the same cycle's SYNC counter
    latches = [f for f in frames if f[2] == 1]
    assert latches and latches[0][1] == round(1.25 * AXIS.counts_per_mm)   # the Z pulse at 1.25 mm, exactly
    home = next(k for k, f in enumerate(frames) if f[0] & 0x4)
    limit = next(k for k, f in enumerate(frames) if f[0] & 0x2)
    assert feedback[home][0] >= 2.0 * AXIS.counts_per_mm > feedback[home - 1][0]
    assert feedback[limit][0] >= 3.0 * AXIS.counts_per_mm > feedback[limit - 1][0]
    assert node.sdo_read(0x2015, 0) == 0x6 and node.sdo_read(0x2016, 0) == round(1.25 * AXIS.counts_per_mm)
    db = cantools.database.load_string(dbc.shipped_text(), database_format="dbc")
    data = [d for c, d in sent if c == INPUTS_ID][limit]
    theirs = db.decode_message(INPUTS_ID, data)
    ours = codec.describe(INPUTS_ID, data)
    assert ours["kind"] == "inputs"
    assert (theirs["negative_limit"], theirs["positive_limit"], theirs["home_switch"]) == (0, 1, 1)
    assert (theirs["index_latch"], theirs["index_latches"], theirs["sync_echo"]) == (
        ours["index_latch"], ours["latches"], ours["sync"])


def test_the_card_layout_is_unchanged_without_tpdo4():
    node, sent = card(enable_tpdo4=False)
    drive(node, 0.4, 200)
    assert not node.remapped and not [d for c, d in sent if c == INPUTS_ID]
    assert node.sdo_read(0x2017, 0) == 1                      # the latch is there to read by SDO


def test_the_e_stop_is_bit_3_of_the_inputs_and_bit_11_of_the_status_word():
    node, sent = card(enable_tpdo4=True)
    node.inputs.estop = True                                  # what Emulator.set_estop does
    drive(node, 0.0, 3)
    data = [d for c, d in sent if c == INPUTS_ID][-1]
    feedback = codec.decode_feedback([d for c, d in sent if c == ids.TPDO1_BASE + 1][-1])
    assert codec.decode_inputs(data)[0] & 0x8 and feedback[1] & ids.SW_ESTOP
    assert codec.describe(INPUTS_ID, data)["estop"] is True and node.sdo_read(0x2015, 0) & 0x8
    db = cantools.database.load_string(dbc.shipped_text(), database_format="dbc")
    assert db.decode_message(INPUTS_ID, data)["estop"] == 1
