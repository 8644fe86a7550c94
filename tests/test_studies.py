"""Studies from the command line: tiny runs end to end, and the full Table 3 (slow)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from brake_env.studies.__main__ import parse_sets, parse_value
from brake_env.studies.calibration import score
from brake_env.studies.table3 import PAPER_TABLE3, compare_row, run_table3

ROOT = Path(__file__).resolve().parents[1]


def test_table3_cli_tiny(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "brake_env.studies", "table3", "--torques", "25", "--track", "rigid",
         "--set", "irregularity=smooth", "--out", str(tmp_path), "--jobs", "1", "--no-progress"],
        capture_output=True, text=True, cwd=ROOT, check=True)
    assert "Table 3" in out.stdout and "25.0" in out.stdout
    data = json.loads((tmp_path / "table3.json").read_text())
    row = data["rows"][0]
    assert row["torque_knm"] == 25.0 and len(row["lock_time_s"]) == 4
    assert row["check"]["same_wheels_lock"]


def test_set_parsing():
    assert parse_value("2e7") == 2e7 and parse_value("none") is None and parse_value("3") == 3
    assert parse_sets(["winkler_stiffness=2e7", "h1=0.9"]) == {"winkler_stiffness": 2e7, "h1": 0.9}
    with pytest.raises(SystemExit):
        parse_sets(["no_such=1"])


def test_compare_row_and_score():
    good = {"torque_knm": 11.0, "braking_time_s": 26.7, "lock_time_s": [None, 3.9, None, 3.6]}
    chk = compare_row(good)
    assert chk["same_wheels_lock"] and chk["ok"] and chk["max_lock_error_s"] == pytest.approx(0.1)
    bad = {"torque_knm": 11.0, "braking_time_s": 26.7, "lock_time_s": [None, None, None, 3.6]}
    assert not compare_row(bad)["ok"]
    assert score([bad])[0] == 1 and score([good])[0] == 0


@pytest.mark.slow
def test_table3_reproduces_the_paper():
    rows = run_table3(progress=False)
    assert len(rows) == len(PAPER_TABLE3)
    for row in rows:
        assert row["check"]["same_wheels_lock"], row
        assert row["check"]["tb_rel_error"] <= 0.04, row
        assert row["check"]["max_lock_error_s"] <= 0.5, row


FAST = {"track": "rigid", "irregularity": "smooth"}


def test_thresholds_are_ordered(tmp_path):
    from brake_env.studies.paper import run_thresholds

    runner = {"jobs": 2, "progress": False, "cache_dir": tmp_path / "cache"}
    rows = run_thresholds(((50.0, "dry"), (70.0, "dry"), (90.0, "dry"), (70.0, "wet")), runner=runner,
                          tolerance_nm=200.0, **FAST)
    t = {(r["initial_speed_mps"], r["rail"]): r for r in rows}
    for r in rows:
        assert r["optimal_torque_nm"] < r["critical_torque_nm"]
    assert t[(50.0, "dry")]["optimal_torque_nm"] > t[(70.0, "dry")]["optimal_torque_nm"] > t[(90.0, "dry")]["optimal_torque_nm"]
    assert t[(70.0, "wet")]["optimal_torque_nm"] < t[(70.0, "dry")]["optimal_torque_nm"]
    assert t[(70.0, "wet")]["critical_torque_nm"] < t[(70.0, "dry")]["critical_torque_nm"]


def test_cache_returns_the_same_numbers_without_running(tmp_path, monkeypatch):
    from brake_env.studies import runner as runner_mod
    from brake_env.studies.paper import run_sweep

    opts = dict(torques_knm=[8.0, 14.0], speeds=(40.0,), rails=("dry",), **FAST)
    runner = {"jobs": 1, "progress": False, "cache_dir": tmp_path / "cache"}
    first = run_sweep(runner=runner, **opts)
    assert len(list((tmp_path / "cache").glob("*.json"))) == 2

    def boom(**kwargs):
        raise AssertionError("a cached case ran again")

    monkeypatch.setattr("brake_env.studies.table3.simulate_braking", boom)
    again = run_sweep(runner=runner, **opts)
    assert again == first
    assert runner_mod.case_key(boom, {"a": 1}) != runner_mod.case_key(boom, {"a": 2})


@pytest.mark.parametrize("study", ["sweep", "verify", "history", "thresholds"])
def test_each_study_tiny_end_to_end(tmp_path, study):
    extra = {
        "sweep": ["--torques", "6", "15", "--speeds", "40", "--rails", "dry", "--track", "rigid"],
        "verify": ["--duration", "0.3"],
        "history": ["--initial-speed", "30", "--track", "rigid"],
        "thresholds": ["--track", "rigid", "--set", "irregularity=smooth", "--threshold-tolerance", "500"],
    }[study]
    cmd = [sys.executable, "-m", "brake_env.studies", study, "--out", str(tmp_path), "--jobs", "2", "--no-progress", *extra]
    if study == "thresholds":
        cmd += ["--set", "max_duration_s=120"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    assert (tmp_path / f"{study}.json").exists()
    if study != "thresholds":
        assert list(tmp_path.glob("*.png"))
    rerun = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert rerun.stdout.split("wrote")[0] == res.stdout.split("wrote")[0]      # same table, from the cache


def test_all_writes_a_report(tmp_path):
    res = subprocess.run([sys.executable, "-m", "brake_env.studies", "all", "--out", str(tmp_path), "--jobs", "2",
                          "--no-progress", "--track", "rigid", "--set", "irregularity=smooth", "--torques", "10", "25",
                          "--speeds", "40", "--rails", "dry", "--duration", "0.2", "--set", "max_duration_s=100",
                          "--threshold-tolerance", "1000"],
                         capture_output=True, text=True, cwd=ROOT, timeout=1200)
    assert res.returncode == 0, res.stderr[-3000:]
    report = (tmp_path / "report.md").read_text()
    for title in ("Table 3", "Thresholds", "Torque sweep", "MEM against FEM", "Braking history", "Sensitivity"):
        assert title in report
    assert "sweep_dry.png" in report


def test_ray_runner_gives_the_local_results():
    ray = pytest.importorskip("ray")
    from brake_env.studies.runner import run_cases
    from brake_env.studies.table3 import table3_case

    cases = [dict(torque_knm=t, initial_speed_mps=30.0, **FAST) for t in (6.0, 20.0)]
    local = run_cases(table3_case, cases, jobs=1, progress=False)
    remote = run_cases(table3_case, cases, progress=False, ray_address="local")
    assert not ray.is_initialized()        # the runner stopped the instance it started
    for a, b in zip(local, remote):
        assert a["braking_time_s"] == b["braking_time_s"] and a["lock_time_s"] == b["lock_time_s"]


def test_ray_connection_failures_are_one_line_errors_naming_the_address(monkeypatch):
    # without touching the network: Ray's own connection errors, raised by a stand-in for ray.init
    ray = pytest.importorskip("ray")
    from brake_env.studies.ray_backend import run_on_ray

    class AuthenticationError(Exception):
        pass

    def refuse(*args, **kwargs):
        raise AuthenticationError("Authentication failed: the token does not match\nmore detail")

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", refuse)
    with pytest.raises(SystemExit) as err:
        run_on_ray(dict, [{}], "ray://head:10001")
    message = str(err.value)
    assert message.startswith("--ray ray://head:10001: cannot connect") and "AuthenticationError" in message
    assert "\n" not in message
