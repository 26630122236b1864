"""The manual (docs/, Sphinx with MyST) builds with warnings as errors, the README stays a front page,
and every relative link in the README and the manual names a file that exists."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def _pages() -> list[Path]:
    return [ROOT / "README.md", *sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts)]


@pytest.mark.slow
def test_the_manual_builds_with_warnings_as_errors(tmp_path):
    pytest.importorskip("sphinx")
    pytest.importorskip("myst_parser")
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                           str(DOCS), str(tmp_path / "html")], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    api = (tmp_path / "html" / "api.html").read_text(encoding="utf-8")
    for name in ("load_machine", "design_machine", "MotionCard", "Scheduler", "read_log"):
        assert f'<span class="pre">{name}</span>' in api, f"{name} missing from the API reference"


def test_every_page_is_in_the_manuals_table_of_contents():
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    listed = set(re.findall(r"^(manual/[\w-]+|architecture|api)$", index, flags=re.M))
    pages = {str(p.relative_to(DOCS).with_suffix("")) for p in _pages()[1:] if p.name != "index.md"}
    assert pages == listed, f"not in the table of contents: {sorted(pages - listed)}; listed but absent: " \
                            f"{sorted(listed - pages)}"


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_names_a_file_that_exists(page):
    text = page.read_text(encoding="utf-8")
    broken = [t for t in LINK.findall(text) if "://" not in t and not (page.parent / t).exists()]
    assert not broken, f"{page.relative_to(ROOT)}: broken links {broken}"


def test_the_readme_is_a_front_page():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 150
    for command in ("python3 -m venv .venv && .venv/bin/pip install -q -e '.[plot]' && .venv/bin/motioncard table1",
                    ".venv/bin/python -m pytest"):
        assert command in text
    assert "issue" not in text.lower()
