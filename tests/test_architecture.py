"""The layering of docs/architecture.md holds: import-linter's contracts, no import cycles, a flat driver/."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("machine", "design", "driver", "emulator", "motioncard")
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def lint_imports(cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(cwd))
    return subprocess.run([str(LINT_IMPORTS), "--no-cache"], cwd=cwd, env=env, capture_output=True, text=True)


def test_every_contract_is_kept():
    proc = lint_imports(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 broken" in proc.stdout and " kept" in proc.stdout


@pytest.mark.parametrize("module, bad_import", [
    ("driver/card/dac.py", "import emulator.plant"),              # the driver reaching into the emulator
    ("emulator/plant.py", "import driver.control.pid"),           # the emulator past the protocol
    ("design/poly.py", "import can"),                             # I/O in the design layer
    ("driver/protocol/ids.py", "import driver.card.dac"),         # a lower layer importing a higher one
])
def test_a_broken_layer_is_caught(tmp_path, module, bad_import):
    """The contracts can fail: a copy of the tree with one forbidden import breaks them."""
    for name in (*PACKAGES, "pyproject.toml"):
        src = ROOT / name
        (shutil.copytree if src.is_dir() else shutil.copy)(src, tmp_path / name)
    target = tmp_path / module
    target.write_text(target.read_text() + f"\n{bad_import}  # noqa\n")
    proc = lint_imports(tmp_path)
    assert proc.returncode != 0 and "BROKEN" in proc.stdout, proc.stdout


def _cycles(graph) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    counter = [0]
    for root in sorted(graph.modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter[0]
                    counter[0] += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.find_modules_directly_imported_by(child)))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        m = stack.pop()
                        on_stack.discard(m)
                        comp.append(m)
                        if m == node:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def test_no_import_cycle_between_modules_lazy_imports_included():
    graph = grimp.build_graph(*PACKAGES, include_external_packages=False, cache_dir=None)
    assert len(graph.modules) > 80              # the whole tree was read
    assert _cycles(graph) == []


def test_cycle_finder_finds_a_cycle():
    graph = grimp.ImportGraph()
    for m in ("a", "a.x", "a.y", "a.z"):
        graph.add_module(m)
    graph.add_import(importer="a.x", imported="a.y")
    graph.add_import(importer="a.y", imported="a.x")
    graph.add_import(importer="a.z", imported="a.x")
    assert _cycles(graph) == [["a.x", "a.y"]]


def test_driver_has_at_most_ten_modules_of_its_own():
    modules = [p.name for p in (ROOT / "driver").glob("*.py")]
    assert modules and len(modules) <= 10, modules


NUMERIC_PACKAGES = {"scipy", "matplotlib", "dask", "foxglove"}


def _imported_by(code: str) -> set[str]:
    probe = f"import sys; {code}; print(' '.join(sorted({{m.split('.')[0] for m in sys.modules}})))"
    return set(subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.split())


@pytest.mark.slow
def test_building_the_command_line_imports_no_numerics():
    """Every `motioncard` start (each `motioncard emulate` too) builds the whole parser: that must not
    import scipy, matplotlib, dask or foxglove (it imported scipy.signal through two parsers' defaults:
    2.5 s here, over a minute in the vcan VM)."""
    assert not _imported_by("from motioncard.cli import build_parser; build_parser()") & NUMERIC_PACKAGES
    assert "scipy" in _imported_by("import motioncard.identify.experiment")      # the check sees an import
