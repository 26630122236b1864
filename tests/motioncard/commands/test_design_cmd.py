import json

import pytest

from motioncard.cli import main
from tests.helpers import motioncard_cli


def _run(*args):
    return motioncard_cli(None, *args)


def test_help_explains_every_subcommand():
    proc = _run("--help")
    assert proc.returncode == 0 and "design" in proc.stdout
    proc = _run("design", "--help")
    assert "--dob-cutoff-hz" in proc.stdout and "ascending powers of z^-1" in proc.stdout


def test_design_summary_names_gains_damping_and_bandwidths(capsys):
    assert main(["design"]) == 0
    out = capsys.readouterr().out
    for text in ("axis x", "axis y", "K_p =", "damping", "unacceptable", "preview 11 samples",
                 "-3 dB bandwidth", "cutoff 79.5775 Hz"):
        assert text in out


def test_design_json_to_file_is_loadable_and_honours_overrides(tmp_path):
    out = tmp_path / "d.json"
    assert main(["design", "--json", "-o", str(out), "--dob-cutoff-hz", "60", "--dpf-order", "8",
                 "--dpf-band-hz", "0,100", "--dob-order", "3"]) == 0
    doc = json.loads(out.read_text())
    assert doc["settings"]["dob"] == {"lpf_order": 3, "lpf_cutoff_hz": 60.0}
    assert doc["settings"]["feedforward"] == {"dpf_order": 8, "dpf_band_hz": [0.0, 100.0]}
    assert doc["axes"]["x"]["feedforward"]["preview"] == 9
    assert len(doc["axes"]["x"]["dob"]["q_den"]) == 3 + 2 + 1


@pytest.mark.parametrize("args,match", [
    (["--dob-cutoff-hz", "900"], "--dob-cutoff-hz 900: design.dob.lpf_cutoff_hz = 900.0: must be a finite number in (0, 500) Hz"),
    (["--dob-order", "13"], "--dob-order 13: design.dob.lpf_order = 13: must be an integer in [1, 12]"),
    (["--dpf-band-hz", "100,50"], "--dpf-band-hz 100,50"),
    (["--dpf-order", "2"], "DPF order 2: must be >= the number of unacceptable zeros P = 4"),
])
@pytest.mark.slow
def test_bad_overrides_are_clear_errors(args, match):
    proc = _run("design", *args)
    assert proc.returncode == 2
    assert match in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow
def test_plot_writes_pngs(tmp_path):
    assert main(["design", "--plot", str(tmp_path)]) == 0
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["DPF.png", "QN_axes.png", "R_axes.png", "T_axes.png"]
    assert all((tmp_path / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for f in files)
