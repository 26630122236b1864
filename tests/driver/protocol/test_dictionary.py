"""The node's object dictionary and EDS: canopen's importer reads the shipped file, the file is what
the code generates, and the PDO mappings describe exactly the frames of the codec."""

from pathlib import Path

import pytest
from canopen.objectdictionary import import_od

from driver import protocol
from driver.protocol import ids
from driver.protocol.dictionary import CODEC_LAYOUTS, PRODUCT_CARD, PRODUCT_CIA402, eds_text, mapping_layout
from machine.errors import MotionCardError
from machine.model import load_machine
from tests.helpers import ideal

M = load_machine()
SHIPPED = Path(protocol.__file__).parent / "data" / "card.eds"
SHIPPED_DRIVE = Path(protocol.__file__).parent / "data" / "cia402.eds"


def test_the_shipped_eds_files_are_what_the_code_generates():
    assert SHIPPED.read_text() == eds_text(M, "x")
    assert SHIPPED_DRIVE.read_text() == eds_text(M, "x", "cia402")


def test_canopen_reads_the_drive_eds_as_a_cia402_servo_with_its_modes():
    d = import_od(str(SHIPPED_DRIVE), 3)
    assert d[0x1000].default == 0x00020192 and d[0x1018][2].default == PRODUCT_CIA402
    # PP (bit 0), PV (2), HM (5), IP (6), CSP (7), CSV (8); no torque mode (3, 9): a velocity-loop servo pack
    assert d[0x6502].default == 0b1_1110_0101
    assert d[0x6098].min == -128 and d[0x6099][1].max == d[0x6080].default and d[0x607F].max == d[0x6080].default
    assert d[0x607A].pdo_mappable and d[0x60C1][1].pdo_mappable and d[0x60F4].pdo_mappable
    assert not d[0x6098].pdo_mappable and not d[0x607C].pdo_mappable
    assert d[0x2110].default == pytest.approx(72.2066) and d[0x60FD].description.startswith("bit 0 negative limit")
    assert mapping_layout(d, 0x1400) == "<Hi" and mapping_layout(d, 0x1800) == "<Hi"
    assert [d[0x1600][k].default >> 16 for k in (1, 2)] == [0x6040, 0x60FF]
    assert [d[0x1A00][k].default >> 16 for k in (1, 2)] == [0x6041, 0x6064]
    assert d[0x1400][1].default == ids.RPDO1_BASE + 3 and d[0x1801][1].default & 0x7FF == ids.TPDO2_BASE + 3
    assert d[0x1801][1].default & 0x80000000 and d[0x1400][5].default == 5    # TPDO2 off; 5 ms deadline
    assert d[0x60FF].unit == "inc/s" and d[0x6064].unit == "inc" and d[0x2100].default == M.axes[0].counts_per_mm
    assert d[0x1600][0].writable and d[0x1400][1].writable and d[0x1A00][8].writable


@pytest.mark.parametrize("node_id", [1, 2, 127])
def test_canopen_reads_the_eds_for_any_node_id(node_id):
    d = import_od(str(SHIPPED), node_id)
    assert d[0x1400][1].default == ids.RPDO1_BASE + node_id
    assert d[0x1800][1].default == ids.TPDO1_BASE + node_id
    assert d[0x1018][2].default == PRODUCT_CARD and d[0x1018][4].default == node_id
    assert d[0x1006].default == 1000 and d[0x1019].default == 240 and d[0x1005].default == 0x80
    assert d[0x2100].default == M.axes[0].counts_per_mm


@pytest.mark.parametrize("comm", sorted(CODEC_LAYOUTS))
def test_each_pdo_mapping_is_the_codecs_frame_layout(comm):
    d = import_od(str(SHIPPED), 1)
    assert mapping_layout(d, comm) == CODEC_LAYOUTS[comm]


def test_tpdo2_is_valid_only_when_the_node_sends_it(tmp_path):
    quantized = import_od(str(SHIPPED), 1)
    assert quantized[0x1801][1].default & 0x80000000                      # packaged machine quantizes
    exact = tmp_path / "exact.eds"
    exact.write_text(eds_text(ideal(M, encoder_quantization=False), "x"))
    assert import_od(str(exact), 1)[0x1801][1].default == ids.TPDO2_BASE + 1


def test_absolute_node_id_and_bad_arguments():
    text = eds_text(M, "y", node_id=7)
    assert "DefaultValue=0x187" in text and "$NODEID" not in text
    with pytest.raises(MotionCardError, match=r"node id 0: must be in \[1, 127\]"):
        eds_text(M, "x", node_id=0)
    with pytest.raises(MotionCardError, match="profile 'servo': must be one of card, cia402"):
        eds_text(M, "x", profile="servo")
