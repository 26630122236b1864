"""python's `canopen` library as an independent master against `motioncard emulate` (a real process,
on the local bus and, in vcan-vm, on vcan0): it finds the nodes, reads their identity and device
name by SDO (expedited and segmented), reads the TPDO mapping and sees the frames it describes, and
gets CiA 301 abort codes for what a node refuses."""

import time
from pathlib import Path

import canopen
import pytest

from driver import protocol
from driver.protocol import ids
from driver.protocol.dictionary import PRODUCT_CARD

from tests.helpers import wait_until

from .conftest import START_TIMEOUT_S, EmulatorProcess

pytestmark = [pytest.mark.integration]

EDS = str(Path(protocol.__file__).parent / "data" / "card.eds")


@pytest.fixture
def master(bus_config):
    emulator = EmulatorProcess(bus_config, "--sync-timeout-ms", "10000")
    network = canopen.Network()
    network.connect(**bus_config)
    try:
        nodes = [network.add_node(n, EDS) for n in (1, 2)]
        for n in nodes:
            n.sdo.RESPONSE_TIMEOUT = 5.0                  # vcan-vm is a slow qemu guest
            n.nmt.wait_for_heartbeat(START_TIMEOUT_S)   # booted before we listened: its heartbeat says it is there
        yield network, nodes
    finally:
        network.disconnect()
        code, err = emulator.terminate()
        assert code == 0, err


def test_a_canopen_master_identifies_reads_and_decodes_every_node(master):
    """One emulator for all of it: in vcan-vm each emulator start costs tens of seconds."""
    network, (x, y) = master
    for node, axis in ((x, "x"), (y, "y")):
        assert node.sdo[0x1000].raw == 0
        assert node.sdo[0x1018][2].raw == PRODUCT_CARD and node.sdo[0x1018][4].raw == node.id
        assert node.sdo["Manufacturer device name"].raw.endswith(f"axis {axis}")     # segmented upload
        assert node.sdo[0x1006].raw == 1000 and node.sdo[0x1017].raw == 100
    x.tpdo.read()                                              # the mapping, by SDO
    assert x.tpdo[1].cob_id == ids.TPDO1_BASE + 1
    assert [v.name for v in x.tpdo[1].map] == ["Encoder count", "Status word", "SYNC counter echo",
                                               "Consecutive misses"]
    _refusals_are_cia301_abort_codes(x)
    _the_feedback_pdo_decodes_with_the_mapping_the_master_read(network, x)
    # last: the scanner's answers arrive on the nodes' SDO channels, which the reads above also use
    network.scanner.search()
    deadline = time.monotonic() + 30
    while sorted(network.scanner.nodes) != [1, 2] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert sorted(network.scanner.nodes) == [1, 2]


def _refusals_are_cia301_abort_codes(x):
    for call, code in [(lambda: x.sdo.upload(0x1234, 0), 0x06020000),
                       (lambda: x.sdo.upload(0x1018, 9), 0x06090011),
                       (lambda: x.sdo.download(0x1000, 0, b"\0\0\0\0"), 0x06010002),
                       (lambda: x.sdo.download(0x1003, 0, b"\0\0"), 0x06070010),
                       (lambda: x.sdo.download(0x2000, 0, b"\1\0\0\0"), 0x08000021)]:
        with pytest.raises(canopen.SdoAbortedError) as exc:
            call()
        assert exc.value.code == code


def _the_feedback_pdo_decodes_with_the_mapping_the_master_read(network, x):
    x.nmt.state = "OPERATIONAL"
    got = []
    x.tpdo[1].add_callback(lambda m: got.append({v.name: v.raw for v in m}))
    for k in range(1, 6):                                               # each SYNC's answer before the next
        network.sync.transmit(k)
        wait_until(lambda k=k: len(got) >= k, 30, f"TPDO1's answer to SYNC {k}")
    assert len(got) == 5 and all(set(g) == {"Encoder count", "Status word", "SYNC counter echo", "Consecutive misses"}
                       for g in got)
    assert [g["SYNC counter echo"] for g in got] == list(range(1, len(got) + 1))
