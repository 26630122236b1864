"""Machine description loading: the default loads; every kind of bad file gives one clear line."""

import re

import pytest

from machine.errors import MachineError
from machine.model import default_machine_path, load_machine, parse_machine

DEFAULT_TEXT = default_machine_path().read_text()


def test_default_machine_is_the_paper_dyna_1007():
    m = load_machine()
    assert m.name == "DYNA 1007"
    assert m.period_s == 1e-3
    assert m.axis_names == ("x", "y")
    assert m.axis("x").velocity_num == (0.0, -0.00437948, 0.04225802, 0.09618655)
    assert m.axis("y").velocity_den == (1.0, -0.83356582, -0.04295967, 0.03239339)
    assert m.axis("y").node_id == 2
    assert m.axis("x").dac.lsb_v == pytest.approx(20.0 / 65536)
    assert m.design.damping == 0.707


def _replace(old: str, new: str) -> str:
    assert old in DEFAULT_TEXT, old
    return DEFAULT_TEXT.replace(old, new, 1)


BAD = [
    ("wrong type", _replace("counts_per_mm = 2000.0", 'counts_per_mm = "2000"'),
     r"axes\.x\.encoder\.counts_per_mm = '2000': must be a number"),
    ("missing axis table", DEFAULT_TEXT.split("[axes.x]")[0], r"axes is missing"),
    ("missing field", _replace("bits = 16\n", ""), r"axes\.y\.dac\.bits is missing"),
    ("non-finite coefficient", _replace("velocity_den = [1.0, -0.88944678", "velocity_den = [1.0, nan"),
     r"axes\.x\.velocity_den = .*must be finite"),
    ("infinite coefficient", _replace("0.09618655]", "inf]"), r"axes\.x\.velocity_num = .*must be finite"),
    ("unstable velocity model", _replace("velocity_den = [1.0, -0.88944678, 0.23980063, -0.19529895]",
                                         "velocity_den = [1.0, -2.1, 1.1]"),
     r"axes\.x\.velocity_den = .*unstable: pole of magnitude 1\.1"),
    ("zero DC gain", _replace("velocity_num = [0.0, -0.00437948, 0.04225802, 0.09618655]",
                              "velocity_num = [0.0, 0.5, -0.5]"), r"axes\.x\.velocity_num = .*zero DC gain"),
    ("direct feedthrough", _replace("velocity_num = [0.0, -0.00437948", "velocity_num = [0.1, -0.00437948"),
     r"first coefficient must be 0"),
    ("unknown field", _replace("bits = 16\n", "bits = 16\nbitz = 12\n"), r"axes\.y\.dac\.bitz = 12: unknown field"),
    ("out of range", _replace("damping = 0.707", "damping = 1.5"), r"design\.damping = 1\.5: must be a finite number in \(0, 1\)"),
    ("bad choice", _replace('gain_matching = "balanced"', 'gain_matching = "best"'), r"must be one of"),
    ("band order", _replace("dpf_band_hz = [0.0, 150.0]", "dpf_band_hz = [150.0, 10.0]"), r"dpf_band_hz"),
    ("not toml", "this is = = not toml", r"not valid TOML"),
    ("bool as number", _replace("bits = 16", "bits = true"), r"axes\.x\.dac\.bits = True: must be an integer"),
    ("velocity beyond D/A", _replace("max_velocity_mm_s = 200.0", "max_velocity_mm_s = 900.0"),
     r"exceeds what the D/A can command"),
    ("soft limits crossed", _replace("max_mm = 100.0", "max_mm = -120.0"),
     r"axes\.x\.limits\.max_mm = -120\.0: must be greater than min_mm \(-100 mm\)"),
    ("soft limit not a number", _replace("min_mm = -75.0", 'min_mm = "low"'),
     r"axes\.y\.limits\.min_mm = 'low': must be a number"),
    ("homing method unknown", _replace("method = 5\nsearch", "method = 7\nsearch"),
     r"axes\.x\.homing\.method = 7: not a homing method motioncard implements \(1, 2, 3"),
    ("latch faster than search", _replace("latch_velocity_mm_min = 60.0     # 1 mm/s", "latch_velocity_mm_min = 2400.0   # "),
     r"axes\.x\.homing\.latch_velocity_mm_min = 2400\.0: must be a finite number in \(0, 1200\] mm/min"),
    ("homing faster than the axis", _replace("search_velocity_mm_min = 1200.0  # 20", "search_velocity_mm_min = 20000.0  # "),
     r"axes\.x\.homing\.search_velocity_mm_min = 20000\.0: .*12000\] mm/min"),
    ("G28 position beyond the soft limits", _replace("[axes.x.dac]", "g28_mm = 150.0\n\n[axes.x.dac]"),
     r"axes\.x\.g28_mm = 150\.0: must be a finite number in \[-100, 100\] mm"),
    ("require_homing without a homing table",
     re.sub(r"\[axes\.y\.homing\][^\[]*", "", _replace("# require_homing = true", "require_homing = true")),
     r"require_homing = True: needs an \[axes\.<n>\.homing\] table for every axis \(missing: y\)"),
]


@pytest.mark.parametrize("label,text,match", BAD, ids=[b[0] for b in BAD])
def test_bad_machine_files_give_one_clear_error(label, text, match):
    with pytest.raises(MachineError, match=match) as exc:
        parse_machine(text, source="bad.toml")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("bad.toml")


@pytest.mark.slow
def test_command_line_prints_one_line_and_no_traceback(tmp_path, cli):
    bad = tmp_path / "bad.toml"
    bad.write_text(_replace("velocity_den = [1.0, -0.88944678", "velocity_den = [1.0, nan"))
    proc = cli("design", "--machine", str(bad))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("motioncard: error: ") and "axes.x.velocity_den" in lines[0]
    assert "Traceback" not in proc.stderr


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(MachineError, match="cannot read machine file"):
        load_machine(tmp_path / "nope.toml")


def test_an_axis_copied_in_the_text_is_the_same_axis_under_a_new_name():
    import dataclasses

    from machine.model import with_axis_copy
    m = load_machine()
    m3 = with_axis_copy(m, "y", "z")
    assert parse_machine(m3.text) == m3                 # its text is the machine: a file to hand on
    assert m3.axis_names == ("x", "y", "z") and [a.node_id for a in m3.axes] == [1, 2, 3]
    assert m3.axes[2] == dataclasses.replace(m3.axes[1], name="z", index=2)
    assert m3.axes[:2] == m.axes and m3.emulator == m.emulator
    with pytest.raises(MachineError, match="'x' exists already"):
        with_axis_copy(m, "y", "x")
    with pytest.raises(MachineError, match="no axis 'q'"):
        with_axis_copy(m, "q", "z")


def test_a_copied_cia406_axis_takes_the_modules_next_free_output_and_no_switches():
    import dataclasses

    from machine.model import AxisIo, with_axis_copy
    m = load_machine("dyna1007-io")
    m3 = with_axis_copy(m, "y", "z")                    # what `motioncard bench --axes 3` does
    assert parse_machine(m3.text) == m3 and m3.axes[:2] == m.axes
    assert m3.axes[2].io == AxisIo(output=3, servo_on_bit=2) and m3.axes[2].homing is None
    assert m3.axes[2] == dataclasses.replace(m3.axes[1], name="z", index=2, io=m3.axes[2].io, homing=None)
    m4 = with_axis_copy(m3, "z", "a")
    assert [a.io.output for a in m4.axes] == [1, 2, 3, 4] and [a.io.servo_on_bit for a in m4.axes] == [0, 1, 2, 3]
    with pytest.raises(MachineError, match="every analog output of the CiA 401 module \\(1-4\\) is taken"):
        with_axis_copy(m4, "a", "b")


def test_the_emulator_is_never_given_a_file_that_differs_from_the_machine(tmp_path):
    import dataclasses

    from machine.errors import MotionCardError
    from motioncard.bench.realtime import with_axes
    from motioncard.run.runner import emulator_machine_file
    m = load_machine()
    assert emulator_machine_file(m) == m.source
    with pytest.raises(MotionCardError, match="differs from this file"):
        emulator_machine_file(dataclasses.replace(m, period_s=0.002))
    with pytest.raises(MotionCardError, match="has no file"):
        emulator_machine_file(dataclasses.replace(m, source="<memory>"))
    m3 = with_axes(m, 3, tmp_path)                  # the bench's 3-axis machine: written, then loaded
    assert emulator_machine_file(m3) == str(tmp_path / "machine-3-axes.toml")
    assert load_machine(m3.source).axis_names == ("x", "y", "z")


def test_overrides_are_validated_by_the_file_validator_and_name_their_source():
    from machine.overrides import with_overrides
    m = load_machine()
    changed = with_overrides(m, {"design.dob.lpf_order": 3, "axes.x.emulator.mismatch_gain": 1.1})
    assert changed.design.dob_lpf_order == 3 and changed.axis("x").emulation.mismatch_gain == 1.1
    assert changed.axis("y") == m.axis("y") and changed.text == m.text
    assert changed.overrides == (("design.dob.lpf_order", 3), ("axes.x.emulator.mismatch_gain", 1.1))
    again = with_overrides(changed, {"design.feedforward.dpf_order": 12})      # earlier overrides are kept
    assert again.design.dob_lpf_order == 3 and again.design.dpf_order == 12
    with pytest.raises(MachineError, match=r"^--dob-order 13: design.dob.lpf_order = 13: must be an integer in \[1, 12\]$"):
        with_overrides(m, {"design.dob.lpf_order": 13}, source="--dob-order 13")
    with pytest.raises(MachineError, match=r"design.dob.lpf_ordr = 3: unknown field \(allowed here: .*lpf_order"):
        with_overrides(m, {"design.dob.lpf_ordr": 3})
    with pytest.raises(MachineError, match="axes.z.velocity_num is missing"):
        with_overrides(m, {"axes.z.dac.bits": 12})
    with pytest.raises(MachineError, match="name is a value, not a table"):
        with_overrides(m, {"name.x": 1})


def test_the_master_node_id_must_not_be_an_axis_node(tmp_path):
    import re

    from machine.errors import MachineError
    from machine.model import default_machine_path, parse_machine
    text = default_machine_path().read_text()
    bad = re.sub(r"(?m)^\[bus\]$", "[bus]\nmaster_node_id = 2", text)
    with pytest.raises(MachineError, match=r"bus.master_node_id = 2: is the node id of axis y .* use 3-127"):
        parse_machine(bad, source="m.toml")
    good = parse_machine(re.sub(r"(?m)^\[bus\]$", "[bus]\nmaster_node_id = 127\nmaster_heartbeat_ms = 50", text))
    assert good.master_node_id == 127 and good.master_heartbeat_s == pytest.approx(0.05)


def test_a_packaged_machine_is_loaded_by_its_name(tmp_path, monkeypatch):
    from machine.errors import MachineError
    from machine.model import packaged_machines
    assert "dyna1007" in packaged_machines()
    assert load_machine("dyna1007") == load_machine()
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MachineError, match=r"machine 'dyna1008': no such file, and no packaged machine .*dyna1007"):
        load_machine("dyna1008")
    (tmp_path / "dyna1007").write_text(default_machine_path().read_text())    # a file of that name wins
    assert load_machine("dyna1007").source == "dyna1007"


IO_TEXT = (default_machine_path().parent / "dyna1007-io.toml").read_text()


def test_the_packaged_io_machine_is_the_paper_machine_on_a_cia401_module_and_cia406_encoders():
    io, paper = load_machine("dyna1007-io"), load_machine()
    assert io.io_module_node_id == 10 and [a.profile for a in io.axes] == ["cia406", "cia406"]
    assert [(a.io.output, a.io.servo_on_bit) for a in io.axes] == [(1, 0), (2, 1)]
    for a, b in zip(io.axes, paper.axes):       # the same servo packs behind other frames
        assert (a.velocity_num, a.velocity_den, a.dac, a.counts_per_mm, a.limits) == \
               (b.velocity_num, b.velocity_den, b.dac, b.counts_per_mm, b.limits)


@pytest.mark.parametrize("old,new,match", [
    ("output = 2 ", "output = 1 ", r"axes.y.io.output = 1: axis x is wired to that analog output of the module already"),
    ("servo_on_bit = 1 ", "servo_on_bit = 0 ", r"axes.y.io.servo_on_bit = 0: axis x is wired to that servo-on bit"),
    ("module_node_id = 10", "module_node_id = 2", r"io.module_node_id = 2: is axis y's node id"),
    ("[io]\n# the CiA 401 module: its node id (the encoders are the axes' nodes, 1 and 2)\nmodule_node_id = 10\n"
     "estop_input = 7 ", "", r"io = None: is required: axis x, y has profile cia406"),
    ("output = 2 ", "output = 5 ", r"axes.y.io.output = 5: .*\[1, 4\]"),
    ('[axes.y]\nprofile = "cia406"', '[axes.y]\nprofile = "card"', r"axes.y.io = .*: is for a cia406 axis.*this axis is card"),
    ("bits = 16", "bits = 12", r"axes.x.io.output = 1: is a 16-bit output of the CiA 401 module.*bits = 12"),
    ("home_input = 5", "home_input = 2", r"axes.y.io.home_input = 2: input 2 of the module is axes.x.io.home_input"),
    ("negative_limit_input = 3", "negative_limit_input = 7",
     r"axes.y.io.negative_limit_input = 7: input 7 of the module is \[io\] estop_input already"),
    ("estop_input = 7 ", "estop_input = 8 ", r"io.estop_input = 8: .*\[0, 7\]"),
    ("home_input = 2", "home_input = -1", r"axes.x.io.home_input = -1: .*\[0, 7\]"),
    ("method = 21\n", "method = 5\n", r"axes.x.homing.method = 5: is not a method of a cia406 axis.*latches no index"),
    ("home_input = 2\n", "", r"axes.x.homing.method = 21: searches the home switch.*set home_input"),
])
def test_an_io_machine_file_that_cannot_be_wired_is_one_line(old, new, match):
    assert old in IO_TEXT
    with pytest.raises(MachineError, match=match):
        parse_machine(IO_TEXT.replace(old, new, 1), source="io.toml")
