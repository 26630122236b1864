"""Table I keyed by the paper's cases: the published figures, the lookups, the errors."""

import pytest

from driver.control.cases import Case
from machine.errors import MotionCardError
from machine.paper import FEEDS_MM_MIN, TABLE_I, PaperCase, TableICell, paper_case, table_i


def test_table_i_holds_the_published_cells_of_every_case_at_both_feeds():
    assert set(TABLE_I) == {(f, c) for f in FEEDS_MM_MIN for c in PaperCase}
    assert table_i(5000.0, PaperCase.C) == TableICell(contour_rms_mm=0.0041, tracking_rms_mm=0.0052)
    assert table_i(600, PaperCase.B).contour_rms_mm == 0.0016
    assert table_i(600.0, PaperCase.A).tracking_rms_mm == 0.2046


def test_a_cell_is_found_by_the_paper_case_the_drivers_case_or_the_name():
    assert TABLE_I[(5000.0, "A")] is TABLE_I[(5000.0, PaperCase.A)]        # a PaperCase hashes as its name
    assert table_i(5000.0, Case.B) is table_i(5000.0, "b") is TABLE_I[(5000.0, PaperCase.B)]
    assert [c.paper_case for c in (Case.A, Case.B, Case.C, Case.CCC)] == [PaperCase.A, PaperCase.B, PaperCase.C, None]
    assert paper_case("CCF") is None and paper_case(Case.C) is PaperCase.C


@pytest.mark.parametrize("feed, case", [(700.0, "A"), (5000.0, "CCC"), (600.0, Case.CFF)])
def test_a_cell_the_paper_did_not_publish_is_refused_naming_what_it_did(feed, case):
    with pytest.raises(MotionCardError, match=r"its cases are A, B, C and its feeds 5000 and 600 mm/min"):
        table_i(feed, case)
