"""The manual's field reference is the validator's: generated from what it reads, so it cannot drift."""

from __future__ import annotations

from pathlib import Path

from machine import fields
from machine.field_reference import markdown, reference
from machine.model import load_machine

PAGE = Path(__file__).resolve().parents[2] / "docs" / "manual" / "machine-fields.md"


def test_the_page_is_what_the_validator_reads_now():
    assert PAGE.read_text(encoding="utf-8") == markdown(reference()), (
        "docs/manual/machine-fields.md is stale: python -m machine.field_reference > docs/manual/machine-fields.md")


def test_the_reference_knows_kinds_defaults_ranges_and_optional_fields():
    rows = {f.path: f for f in reference()}
    v = rows["axes.<axis>.limits.max_velocity_mm_s"]
    assert (v.kind, v.default, v.allowed) == ("number", fields.REQUIRED, "in (0, inf) mm/s")
    assert rows["axes.<axis>.profile"].allowed == "one of card, cia402, cia406"
    assert rows["axes.<axis>.limits.travel_mm"].default == fields.OPTIONAL       # read only when it is there
    assert rows["design.dob.lpf_order"].default == 5
    assert not [p for p in rows if ".x." in p or ".y." in p or ".z." in p]     # axis names generalised


def test_nothing_is_recorded_outside_recording():
    with fields.recording() as uses:
        pass
    load_machine()
    assert uses == [] and fields._recording is None
