"""experiments/: every probe runs (``--help`` after its imports prints what it found), and one reproduces the
figures its docstring records."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROBES = sorted(p.stem for p in (ROOT / "experiments" / "probes").glob("*.py") if not p.stem.startswith("_"))


def test_there_are_probes():
    assert len(PROBES) >= 7


@pytest.mark.parametrize("name", PROBES)
def test_every_probe_imports_and_says_what_it_found(name):
    res = subprocess.run([sys.executable, "-m", f"experiments.probes.{name}", "--help"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "Found:" in res.stdout and f"python -m experiments.probes.{name}" in res.stdout


def test_the_rate_law_probe_reproduces_its_recorded_figures():
    """Its docstring: GAIN 15 at 2 %: 1060 m dry, 1307 m wet at 70 m/s (slip-pi 709 / 1290 m)."""
    res = subprocess.run([sys.executable, "-m", "experiments.probes.rate_law_check", "15", "0.02", "40000"], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    dry = float(re.search(r"dry ([0-9.]+) m", res.stdout).group(1))
    wet = float(re.search(r"wet ([0-9.]+) m", res.stdout).group(1))
    assert abs(dry - 1060.0) < 1.0 and abs(wet - 1307.0) < 1.0
