"""The case registry: the built-in cases by name, plug-ins through the entry point group
``motioncard.cases`` (fake entry points here; examples/zpetc_case is a real one), every way a plug-in
can be wrong as one line naming it while the built-in cases still work, and a plug-in's design as
the controller runs it (an identity feedforward is case B, tick for tick)."""

from importlib.metadata import EntryPoint

import numpy as np
import pytest

from design.document import build_document
from design.machine_design import design_machine
from driver.control import cases as cases_module
from driver.control.cases import BUILT_IN, GROUP, Case, ControlCase, case_document
from driver.control.controller import Controller
from machine.errors import MotionCardError, PluginError
from machine.model import load_machine

MACHINE = load_machine()
DOC = build_document(design_machine(MACHINE))


def identity(machine, doc):
    return {a.name: {"feedforward": {"num": [1.0], "den": [1.0], "preview": 0}} for a in machine.axes}


IDENTITY = ControlCase("IDFF", "B with an identity feedforward", observer=True, feedforward=True, design=identity)
NOT_A_CASE = 42
SHADOW = ControlCase("c", "takes case C's name", observer=True, feedforward=True, design=identity)
TUNED = ControlCase("TUN", "claims the tuned design", observer=True, feedforward=True, tuned=True, design=identity)


def raising(machine, doc):
    raise ZeroDivisionError("no plant")


def make_unstable(machine, doc):
    return {"x": {"feedforward": {"num": [1.0], "den": [1.0, -1.5], "preview": 0}}}


RAISES = ControlCase("RAISES", "its design raises", observer=True, feedforward=True, design=raising)
UNSTABLE = ControlCase("UNSTABLE", "an unstable feedforward", observer=True, feedforward=True, design=make_unstable)


@pytest.fixture
def plugins(monkeypatch):
    """Install fake entry points (name -> target in this module) next to the real ones."""
    real = cases_module.metadata.entry_points

    def install(**targets):
        fake = [EntryPoint(name, target, GROUP) for name, target in targets.items()]
        monkeypatch.setattr(cases_module.metadata, "entry_points",
                            lambda group=None: fake + list(real(group=group)) if group == GROUP else real(group=group))
        Case.reload()
    yield install
    monkeypatch.undo()
    Case.reload()


def test_the_built_in_cases_are_registrations_in_the_papers_order():
    assert [c.name for c in BUILT_IN] == ["A", "B", "C", "CCC", "CFF", "CCF", "CCFT"]
    assert Case("c") is Case.C and Case.parse("ccft") is Case.CCFT and Case.C.value == "C"
    assert [c.name for c in Case if c.paper] == ["A", "B", "C"]
    assert (Case.A.observer, Case.B.observer, Case.B.feedforward, Case.C.feedforward) == (False, True, False, True)
    with pytest.raises(MotionCardError, match=r"case 'D': must be one of A, B, C, CCC, CFF, CCF, CCFT"):
        Case("D")


def test_a_plugin_case_is_found_and_broken_ones_are_one_line_each(plugins):
    here = __name__
    plugins(idff=f"{here}:IDENTITY", nothing=f"{here}:NOT_A_CASE", gone="no_such_module_xyz:CASE",
            shadow=f"{here}:SHADOW", tun=f"{here}:TUNED")
    assert Case("idff").plugin.target == f"{here}:IDENTITY" and Case("IDFF").name == "IDFF"
    problems = Case.problems()
    assert len(problems) == 4
    assert any(p.startswith("case plug-in nothing ") and "is a int, not a ControlCase" in p for p in problems)
    assert any(p.startswith("case plug-in gone ") and "failed to import: ModuleNotFoundError" in p for p in problems)
    assert any(p.startswith("case plug-in shadow ") and "a built-in case's name: it is ignored" in p for p in problems)
    assert any(p.startswith("case plug-in tun ") and "tuned = true is case CCFT's" in p for p in problems)
    assert Case("C") is Case.C and Case("c").plugin is None                # the built-in is untouched
    with pytest.raises(MotionCardError, match="failed to import") as e:
        Case("GONE")
    assert "\n" not in str(e.value)


def test_a_plugins_design_is_checked_and_each_fault_names_it(plugins):
    here = __name__
    plugins(raises=f"{here}:RAISES", unstable=f"{here}:UNSTABLE")
    with pytest.raises(PluginError, match=r"^case RAISES \(plug-in raises .*\): its design raised "
                                              r"ZeroDivisionError: no plant$"):
        Controller(MACHINE, DOC, Case("raises"))
    with pytest.raises(MotionCardError, match=r"axis x: feedforward: unstable: a pole of radius 1.5"):
        Controller(MACHINE, DOC, Case("unstable"))
    Controller(MACHINE, DOC, Case.C)                                         # built-ins still work


@pytest.mark.parametrize("blocks, message", [
    ({"z": {}}, r"its design has an axis 'z'; the machine has x, y"),
    ({"x": {"dob": {}}}, r"axis x: block 'dob' is not one a plug-in designs \(feedforward, law\)"),
    ({"x": {"feedforward": {"num": [1.0], "den": [1.0]}}}, r"must have exactly num, den, preview"),
    ({"x": {"feedforward": {"num": [1.0], "den": [2.0], "preview": 0}}}, r"the denominator must be monic"),
    ({"x": {"feedforward": {"num": [float("nan")], "den": [1.0], "preview": 0}}}, r"non-empty list of finite"),
    ({"x": {"feedforward": {"num": [1.0], "den": [1.0], "preview": -1}}}, r"preview = -1: must be an integer"),
    ([1, 2], r"its design returned a list"),
])
def test_a_malformed_design_is_one_line(blocks, message):
    case = ControlCase("BAD", "malformed", observer=True, feedforward=True, design=lambda m, d: blocks)
    with pytest.raises(MotionCardError, match=message):
        case_document(MACHINE, DOC, case)


def test_an_identity_feedforward_plugin_runs_exactly_as_case_b():
    """The plug-in's design goes into the document once (cases.IDFF, with its laws), and the controller
    built from it gives case B's volts tick for tick: the feedforward is the plug-in's, the rest shared."""
    doc = case_document(MACHINE, DOC, IDENTITY)
    assert doc["cases"]["IDFF"]["laws"] == {"observer": True, "feedforward": True, "coupled": False,
                                            "friction_feedforward": False, "law": False}
    assert "cases" not in DOC and case_document(MACHINE, doc, IDENTITY) is doc      # not designed twice
    ours, b = Controller(MACHINE, DOC, IDENTITY), Controller(MACHINE, DOC, Case.B)
    assert ours.design_doc["cases"]["IDFF"]["axes"]["x"]["feedforward"]["num"] == [1.0]
    rng = np.random.default_rng(3)
    p = np.zeros(2)
    for k in range(300):
        r = np.array([np.sin(k / 40.0), np.cos(k / 40.0)]) * 5.0
        for i, (a, c) in enumerate(zip(ours.axes, b.axes)):
            fresh = bool(rng.random() > 0.1)
            assert a.update(r[i], r[i], p[i], fresh) == c.update(r[i], r[i], p[i], fresh)
            a.commit(k % 50 - 25)
            c.commit(k % 50 - 25)
        p += rng.normal(0, 0.01, 2)


def test_a_logged_plugin_case_replays_from_its_document_without_the_plugin():
    doc = case_document(MACHINE, DOC, IDENTITY)
    case = Case.of_log("IDFF", doc)                                         # not registered here
    assert case.laws() == IDENTITY.laws() and case.plugin is not None
    ctl = Controller(MACHINE, doc, case)
    assert ctl.axes[0].law.feedforward is not None and ctl.axes[0].preview == 0
    with pytest.raises(MotionCardError, match=r"case 'IDFF': must be one of"):
        Case.of_log("IDFF", DOC)                                            # neither installed nor recorded
    bad = {**doc, "cases": {"IDFF": {**doc["cases"]["IDFF"], "axes": {"x": {"feedforward": {"num": [1.0],
                                                                                           "den": [1.0, 2.0],
                                                                                           "preview": 0}}}}}}
    with pytest.raises(MotionCardError, match=r"design document: cases.IDFF: axis x: feedforward: unstable"):
        Controller(MACHINE, bad, case)
