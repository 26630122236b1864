"""`motioncard plan --start-mm`: where a program in machine coordinates (G53 / G28 / G30) starts, checked
against the axes and their soft limits; in-process through the command's own entry point."""

import json

import pytest

from motioncard.cli import main

PROGRAM = "G21 G90 (machine coordinates)\nG53 G0 X10 Y10\nG28\nM2\n"   # dyna1007-xyz's G28: x 0, y 0, z 45


def _plan(capsys, program, *args):
    code = main(["plan", str(program), "--machine", "dyna1007-xyz", *args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def program(tmp_path):
    path = tmp_path / "g28.ngc"
    path.write_text(PROGRAM)
    return path


def test_a_machine_coordinate_program_is_planned_from_the_given_start(capsys, program):
    code, out, err = _plan(capsys, program, "--json", "--start-mm", "40,35,-20")
    assert code == 0 and "machine coordinates" not in err
    given = json.loads(out)
    code, out, err = _plan(capsys, program, "--json")
    assert code == 0 and "planned from machine zero (--start-mm gives where the axes stand)" in err
    zero = json.loads(out)
    # from (40, 35, -20) the G0 to (10, 10) is 30 / 25 mm and the G28 lifts z 65 mm; from zero 10 / 10
    # and 45 mm: the longer moves take longer
    assert given["cycle_time_s"] > zero["cycle_time_s"] + 0.1
    assert given["moves"] == zero["moves"]


def test_a_start_that_does_not_fit_the_machine_is_one_line_naming_it(capsys, program):
    code, out, err = _plan(capsys, program, "--start-mm", "20,35")
    assert code == 2 and out == ""
    assert err.strip() == ("motioncard: error: --start-mm: 2 value(s) for 3 axes (x, y, z): give one per axis, "
                           "in that order")
    code, out, err = _plan(capsys, program, "--start-mm", "20,35,60")
    assert code == 2 and "axis z at 60 mm is outside its soft limits [-50, 50] mm" in err
    with pytest.raises(SystemExit) as exc:
        main(["plan", str(program), "--start-mm", "1,a,3"])
    assert exc.value.code == 2 and "'1,a,3': expected numbers separated by commas" in capsys.readouterr().err


def test_a_start_changes_nothing_for_a_program_in_work_coordinates(capsys, tmp_path):
    path = tmp_path / "work.ngc"
    path.write_text("G21 G90\nG0 X10 Y10\nG1 X20 F1200\nM2\n")
    code, out, err = _plan(capsys, path, "--json", "--start-mm", "40,35,-20")
    assert code == 0 and "does not address machine coordinates: --start-mm changes nothing" in err
    with_start = json.loads(out)
    code, out, _ = _plan(capsys, path, "--json")
    assert json.loads(out) == with_start


def test_plan_says_what_g64_q_joined_and_how_far_the_programmed_points_lie(capsys, tmp_path):
    path = tmp_path / "chain.ngc"
    path.write_text("G21 G90 G64 P0.01\nF1200\n" + "".join(f"G1 X{0.05 * k:.2f} Y{0.003 * (k % 2):.3f}\n"
                                                           for k in range(1, 41)) + "M2\n")
    code, out, err = _plan(capsys, path, "--json")
    merged = json.loads(out)
    assert code == 0 and merged["moves"] == 1
    assert merged["naive_cam"] == {"chains": 1, "moves_joined": 40, "moves_removed": 39,
                                   "deviation_max_mm": pytest.approx(0.003, abs=1e-9)}
    code, out, err = _plan(capsys, path)
    assert "G64 Q: 40 short collinear moves joined into 1, the programmed points within 3.00 um of them" in out
    path.write_text(path.read_text().replace("G64 P0.01", "G64 P0.01 Q0"))
    code, out, err = _plan(capsys, path, "--json")
    assert json.loads(out)["moves"] == 40 and "G64 Q" not in out
