"""Packaging rules of the Python client: one version, no import-path hacks, one way to start a
server, licence files, and a build that writes nothing into the source tree."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import octopus_arm
from octopus_harness import REPO

PYTHON_DIRS = [REPO / "tests", REPO / "scripts", REPO / "clients" / "python"]


def python_files():
    for d in PYTHON_DIRS:
        for p in d.rglob("*.py"):
            if ".venv" not in p.parts and "site-packages" not in p.parts:
                yield p


def test_the_client_version_is_the_workspace_version():
    cargo = (REPO / "Cargo.toml").read_text()
    workspace = re.search(r'\[workspace\.package\][^\[]*?version\s*=\s*"([^"]+)"', cargo, re.S)
    assert workspace and octopus_arm.__version__ == workspace.group(1)
    # Written once: pyproject takes it from octopus_arm/_version.py.
    pyproject = (REPO / "clients" / "python" / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in pyproject and re.search(r"^version\s*=", pyproject, re.M) is None
    hits = [p for p in python_files() if re.search(r'__version__\s*=\s*"', p.read_text())]
    assert [p.name for p in hits] == ["_version.py"]
    # Nor is it repeated as a literal (a test that names it goes stale at the next release).
    literal = re.compile(r"[\"'/]" + re.escape(octopus_arm.__version__) + r"[\"']")
    repeated = [str(p.relative_to(REPO)) for p in python_files() if p.name != "_version.py" and literal.search(p.read_text())]
    assert repeated == []


def test_no_import_path_hacks():
    # Scripts, tests and docs import the installed client (`pip install -e clients/python`):
    # no sys.path edits in Python, no PYTHONPATH in the commands the docs and scripts give.
    in_python = re.compile(r"\bsys\.path\.(insert|append|extend)\b|\bsys\.path\s*\+?=[^=]")
    in_commands = re.compile(r"\bPYTHONPATH=")
    offenders = [str(p.relative_to(REPO)) for p in python_files() if in_python.search(p.read_text())]
    docs = [REPO / "README.md", REPO / "BENCHMARKS.md", *(REPO / "docs").rglob("*.md"), *(REPO / "scripts").glob("*.sh")]
    docs += [p for p in python_files()]
    offenders += [str(p.relative_to(REPO)) for p in docs if in_commands.search(p.read_text())]
    assert offenders == []


def test_servers_are_started_by_the_one_helper():
    # `octopus serve --port 0` and the parsing of its addresses (the JSON port's and the legacy
    # port's) live in octopus_arm.server only.
    helper = REPO / "clients" / "python" / "octopus_arm" / "server.py"
    offenders = []
    for p in python_files():
        text = p.read_text()
        if p not in (helper, Path(__file__).resolve()) and (re.search(r"listening on \(", text) or '"--port", "0"' in text):
            offenders.append(str(p.relative_to(REPO)))
    assert offenders == []


def test_licence_files_ship_with_the_client():
    for name in ("LICENSE-MIT", "LICENSE-APACHE"):
        assert (REPO / name).is_file()
        assert (REPO / "clients" / "python" / name).read_text() == (REPO / name).read_text()
    assert "Apache License" in (REPO / "LICENSE-APACHE").read_text()
    assert "Permission is hereby granted" in (REPO / "LICENSE-MIT").read_text()


def test_building_the_wheel_writes_nothing_into_the_tree(tmp_path):
    pytest.importorskip("pip")
    before = set(p for p in (REPO / "clients" / "python").rglob("*") if "__pycache__" not in p.parts)
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(REPO / "clients" / "python")],
        capture_output=True, text=True, timeout=600,
    )
    if out.returncode != 0 and "No matching distribution" in out.stderr:
        pytest.skip("the build backend cannot be fetched here")
    assert out.returncode == 0, out.stderr
    after = set(p for p in (REPO / "clients" / "python").rglob("*") if "__pycache__" not in p.parts)
    assert sorted(map(str, after - before)) == []
    wheels = list(tmp_path.glob("octopus_arm-*.whl"))
    assert len(wheels) == 1
    import zipfile

    names = zipfile.ZipFile(wheels[0]).namelist()
    assert "octopus_arm/client.py" in names and "octopus_arm/py.typed" in names
    assert any(n.endswith("licenses/LICENSE-APACHE") for n in names), names


def test_the_two_pyprojects_declare_the_same_package():
    tomllib = pytest.importorskip("tomllib")
    client = tomllib.loads((REPO / "clients" / "python" / "pyproject.toml").read_text())["project"]
    wheel = tomllib.loads((REPO / "pyproject.toml").read_text())
    project = wheel["project"]
    assert project["name"] == client["name"]
    assert project["optional-dependencies"] == client["optional-dependencies"]
    assert project["dependencies"] == client["dependencies"] == []
    assert project["requires-python"] == client["requires-python"]
    maturin = wheel["tool"]["maturin"]
    assert maturin["bindings"] == "bin" and maturin["module-name"] == "octopus_arm"
    assert (REPO / maturin["manifest-path"]).is_file()
