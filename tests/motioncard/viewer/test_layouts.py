"""The shipped viewer layouts: equal to the code that describes them, and every plot a real field."""

from __future__ import annotations

import json

import pytest

from driver.recording import schema as logschema
from motioncard.viewer.layouts import FORMATS, layout_text, message_paths, shipped_path


@pytest.mark.parametrize("fmt", FORMATS)
def test_the_shipped_layout_is_what_the_code_builds(fmt):
    assert shipped_path(fmt).read_text(encoding="utf-8") == layout_text(fmt), \
        f"regenerate: python -c \"from motioncard.viewer.layouts import *; shipped_path('{fmt}').write_text(layout_text('{fmt}'))\""


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("axes", [("x", "y"), ("x", "y", "z")])
def test_every_plotted_path_is_a_field_of_the_logs_schemas(fmt, axes):
    layout = json.loads(layout_text(fmt, axes))
    paths = message_paths(fmt, layout)
    topics = logschema.topics(axes)
    assert len(paths) == 2 + 2 * len(axes) + 2 * len(axes) + 1
    for path in paths:
        topic, _, field = path.rpartition(".")
        assert topic in topics, path
        assert field in logschema.SCHEMAS[topics[topic]]["properties"], path
    for want in ("/path.contour_error_mm", "/path.tracking_error_mm", "/timing.lateness_us"):
        assert want in paths
    for n in axes:
        for field in ("position_mm", "reference_mm", "dac_v", "disturbance_estimate_mm_s"):
            assert f"/axis/{n}.{field}" in paths
    text = json.dumps(layout)
    assert '"/polar"' in text and '"/events"' in text


def test_the_lichtblick_mosaic_holds_every_panel_once():
    layout = json.loads(layout_text("lichtblick"))
    seen = []

    def walk(node):
        if isinstance(node, str):
            seen.append(node)
        else:
            walk(node["first"])
            walk(node["second"])
    walk(layout["layout"])
    assert sorted(seen) == sorted(layout["configById"])
    kinds = {k.split("!")[0] for k in seen}
    assert kinds == {"Plot", "3D", "RosOut"}


@pytest.mark.slow
def test_the_command_prints_the_shipped_file_and_follows_the_machine(tmp_path, cli):
    r = cli("layout", timeout=120)
    assert r.returncode == 0 and r.stdout == shipped_path("foxglove").read_text(encoding="utf-8")
    from machine.model import load_machine, with_axis_copy
    m = with_axis_copy(load_machine(), "y", "z")
    path = tmp_path / "xyz.toml"
    path.write_text(m.text, encoding="utf-8")
    out = tmp_path / "l.json"
    r = cli("layout", "--machine", str(path), "--format", "lichtblick", "--out", str(out), timeout=120)
    assert r.returncode == 0, r.stderr
    assert "/axis/z.dac_v" in message_paths("lichtblick", json.loads(out.read_text()))
