"""What each emergency means for the run, and what it leaves on the node."""

import pytest

from driver.card.backend import NodeInfo
from driver.card.emcy_consumer import EmcyConsumer, EmcyMeaning, meaning
from driver.protocol import cia402, ids


@pytest.mark.parametrize("code, expected", [
    (ids.EmcyCode.NO_ERROR, EmcyMeaning.NO_FAULT), (ids.EmcyCode.PDO_LENGTH, EmcyMeaning.NO_FAULT),
    (ids.EmcyCode.PROTOCOL, EmcyMeaning.NO_FAULT), (cia402.EMCY_REFERENCE_LIMIT, EmcyMeaning.STOP_INPUT),
    (cia402.EMCY_EXTERNAL, EmcyMeaning.STOP_INPUT), (0x8611, EmcyMeaning.FAULT), (0x2310, EmcyMeaning.FAULT)])
def test_the_meaning_of_each_code(code, expected):
    assert meaning(code) is expected


def test_a_fault_is_kept_until_an_error_reset_and_a_stop_input_leaves_it_alone():
    events = []
    emcy = EmcyConsumer(lambda n, k, d: events.append((n, k, d)))
    node = NodeInfo(3)
    assert emcy.receive(node, (0x8611, 0x20, 7, 1, 0)) is EmcyMeaning.FAULT and node.faulted
    assert emcy.receive(node, (cia402.EMCY_EXTERNAL, 0x01, 0, 2, 0)) is EmcyMeaning.STOP_INPUT and node.faulted
    assert emcy.receive(node, (ids.EmcyCode.NO_ERROR, 0, 0, 3, 0)) is EmcyMeaning.NO_FAULT and not node.faulted
    assert node.emcy_count == 3 and node.last_emcy == (0, 0, 0, 3, 0)
    assert events[0] == (3, "emcy", "code 0x8611 register 0x20 detail 7 count 1")
    assert [k for _, k, _ in events] == ["emcy", "emcy", "emcy_reset"]
