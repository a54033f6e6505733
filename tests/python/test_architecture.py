"""The crates' module layering: no import circles (issue: one vehicle, one path).

A circle (plan → sequence → runner → plan) means no module of it can be read,
tested or replaced alone; tools/modcycles.py finds them from the source.
"""

import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
# sitl is not listed yet: its plant takes the whole SimConfig, which holds the
# sensors' config, and the sensors sample the plant (plant → config → sensors
# → plant); splitting Plant's inputs from SimConfig is the fix.
CRATES = ["autopilot", "mission", "simlink", "qball"]


@pytest.mark.parametrize("crate", CRATES)
def test_no_import_circles(crate):
    r = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "modcycles.py"), str(ROOT / crate / "src")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, f"{crate}: import circles\n{r.stdout}{r.stderr}"
    assert r.stdout.strip().endswith("0 cycles"), r.stdout


def test_the_checker_finds_a_circle(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    (src / "lib.rs").write_text("pub mod a;\npub mod b;\npub mod c;\n")
    (src / "a.rs").write_text("use crate::b::B;\n// crate::c::C in a comment is no import\n")
    (src / "b.rs").write_text("pub struct B;\nfn f() { crate::a::g() }\n")
    (src / "c.rs").write_text("use super::a;\n")
    r = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "modcycles.py"), str(src)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 1
    assert "cycle: a b" in r.stdout, r.stdout
    assert "1 cycles" in r.stdout
