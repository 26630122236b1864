import json

import pytest

from design import document
from machine.errors import DesignError


@pytest.fixture(scope="module")
def doc(machine_design):
    return json.loads(document.dumps(document.build_document(machine_design)))


def test_document_has_every_field_the_runtime_needs(doc, machine_design):
    assert doc["format"] == "motioncard.design" and doc["version"] == 1
    for a in machine_design.axes:
        ax = doc["axes"][a.name]
        assert ax["velocity_num"] == pytest.approx(list(a.velocity.num))
        assert ax["position_gain"] == pytest.approx(a.position.position_gain)
        assert ax["damping"] == pytest.approx(a.position.damping)
        assert ax["dob"]["q_num"] == pytest.approx(list(a.dob.q.num))
        assert ax["dob"]["q_den"] == pytest.approx(list(a.dob.q.den))
        assert ax["feedforward"]["num"] == pytest.approx(list(a.feedforward.num))
        assert ax["feedforward"]["preview"] == a.feedforward.preview
    assert doc["R"]["num"] == pytest.approx(list(machine_design.feedforward.r_coeffs))
    assert document.validate_document(doc) is doc


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d.update(format="other"), "format"),
    (lambda d: d.update(version=99), "version 99"),
    (lambda d: d["axes"]["x"].pop("position_gain"), "axes.x.position_gain is missing"),
    (lambda d: d["axes"]["y"]["dob"].update(q_num=[1.0, "a"]), "axes.y.dob.q_num"),
    (lambda d: d["axes"]["x"]["feedforward"].update(preview=-1), "preview"),
    (lambda d: d["axes"]["x"].update(position_gain=-3.0), "position_gain = -3.0"),
])
def test_validation_names_the_bad_field(doc, mutate, match):
    bad = json.loads(json.dumps(doc))
    mutate(bad)
    with pytest.raises(DesignError, match=match):
        document.validate_document(bad)


def test_load_document_reports_unreadable_and_invalid_json(tmp_path):
    with pytest.raises(DesignError, match="cannot read"):
        document.load_document(tmp_path / "missing.json")
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(DesignError, match="not valid JSON"):
        document.load_document(p)
