"""Faults lose nothing, and a model file never runs code: each fault injected for real where it can be (a SIGKILL
of a child at a save, SIGINT to a training and an evaluation, a file-size limit for a full disk, an unwritable
folder, truncated and crafted files), and the run's state checked afterwards."""

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
TINY = ["--algo", "ppo", "--env", "HSBrakeFast-v0", "--seed", "0", "--no-progress"]
TINY_SET = ["--set", "n_steps=64", "--set", "batch_size=64", "--set", "n_envs=2", "--set", "checkpoint_freq=256"]


def _train(args, timeout=600, driver=None, limit_bytes=None):
    """train.py in a child process (through ``driver``, Python code run before train.py's main, if given; with a
    file-size limit of ``limit_bytes``, the way a full disk fails a write)."""
    def limit():
        if limit_bytes is not None:
            import resource

            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    code = (driver or "") + "\nimport sys\nfrom agents.training.experiment import main\nsys.exit(main(sys.argv[1:]))\n"
    return subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env=ENV, preexec_fn=limit)


def _last_line(res):
    text = (res.stderr.strip() or res.stdout.strip()).splitlines()
    return text[-1] if text else ""


KILL_AT_FINAL_SAVE = """
import os, signal
import agents.rl.checkpoints as ck
from brake_env.atomic_io import atomic_output
real = ck.save_state
def save_state(model, model_path, norm_path):
    if model_path.name == "model.zip":               # write half of the final model, then die
        with atomic_output(model_path, suffix=".zip") as tmp:
            model.save(tmp)
            with open(tmp, "r+b") as fh:
                fh.truncate(fh.seek(0, 2) // 2)
            os.kill(os.getpid(), signal.SIGKILL)
    return real(model, model_path, norm_path)
ck.save_state = save_state
"""


def test_a_kill_during_the_final_save_leaves_the_last_checkpoint_and_resume_continues_from_it(tmp_path):
    out = tmp_path / "run"
    res = _train([*TINY, "--timesteps", "512", "--out", str(out), *TINY_SET], driver=KILL_AT_FINAL_SAVE)
    assert res.returncode == -signal.SIGKILL
    assert not (out / "model.zip").exists() and not (out / "training.json").exists()
    assert (out / "checkpoints" / "model_512_steps.zip").exists()
    res = _train([*TINY, "--timesteps", "768", "--out", str(out), "--resume"])
    assert res.returncode == 0, res.stderr[-2000:]
    assert "resuming from the checkpoint checkpoints/model_512_steps.zip at 512 steps" in res.stdout
    summary = json.loads((out / "training.json").read_text())
    assert summary["finished"] and summary["timesteps"] == 768 and summary["trained_from"] == 512
    # the resumed run's steps/s counts the steps it trained, over its own wall time
    assert summary["steps_per_s"] == pytest.approx(256 / summary["wall_time_s"])
    assert sorted(p.name for p in (out / "tb").iterdir()) == ["ppo_1", "ppo_from_512_0"]


def test_resume_takes_the_newest_complete_state_and_refuses_rather_than_restart(tmp_path):
    out = tmp_path / "run"
    res = _train([*TINY, "--timesteps", "768", "--out", str(out), *TINY_SET])
    assert res.returncode == 0, res.stderr[-2000:]
    # the final model is there but the run never recorded finishing: the newest checkpoint counts
    (out / "training.json").unlink()
    res = _train([*TINY, "--timesteps", "1024", "--out", str(out), "--resume"])
    assert "resuming from the checkpoint checkpoints/model_768_steps.zip at 768 steps" in res.stdout
    assert "training.json does not record a finished run" in res.stdout
    # a checkpoint whose normalisation is missing is not a state: the one before it is
    (out / "training.json").unlink()
    (out / "checkpoints" / "model_vecnormalize_1024_steps.json").unlink()
    res = _train([*TINY, "--timesteps", "1280", "--out", str(out), "--resume"])
    assert "at 768 steps" in res.stdout and "no normalisation saved beside it" in res.stdout
    # nothing complete left: a one-line refusal, and nothing written
    for f in list((out / "checkpoints").glob("*.json")):
        f.unlink()
    (out / "training.json").unlink()
    before = sorted(p.name for p in out.rglob("*"))
    res = _train([*TINY, "--timesteps", "2000", "--out", str(out), "--resume"])
    assert res.returncode != 0 and "no complete state to continue from" in _last_line(res)
    assert sorted(p.name for p in out.rglob("*")) == before


def test_a_resumed_run_drops_the_validation_entries_after_its_state(tmp_path):
    from agents.protocol.validation import ProtocolCallback

    folder = tmp_path / "eval"
    folder.mkdir()
    curve = {"timesteps": [100, 200, 300], "scenarios": ["a"], "over_limit_pct": [[5.0], [3.0], [4.0]],
             "best": {"timesteps": 200, "mean_over_limit_pct": 3.0, "model": "model_200_steps.zip", "env": "x"}}
    (folder / "validation.json").write_text(json.dumps(curve))
    (folder / "model_100_steps.zip").write_bytes(b"x")
    cb = ProtocolCallback(tmp_path, 100)
    cb.resume_at(150)
    assert cb.curve["timesteps"] == [100] and cb.curve["best"]["timesteps"] == 100 and cb._last == 100
    (folder / "validation.json").write_text("{\"timesteps\": [1")
    with pytest.raises(ValueError, match="validation.json: not a validation curve"):
        ProtocolCallback(tmp_path, 100)


def test_ctrl_c_during_training_saves_a_checkpoint_and_says_how_to_resume(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "train.py", *TINY, "--timesteps", "10000000", "--out", str(out),
                             *TINY_SET], cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while not (out / "checkpoints" / "model_256_steps.zip").exists() and time.time() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr[-2000:]
    line = stdout.strip().splitlines()[-1]
    assert line.startswith("train.py: stopped by SIGINT at ") and line.endswith("--resume") and "Traceback" not in stderr
    steps = int(line.split(" at ")[1].split()[0])
    assert (out / "checkpoints" / f"model_{steps}_steps.zip").exists()
    res = _train([*TINY, "--timesteps", str(steps + 256), "--out", str(out), "--resume"])
    assert res.returncode == 0 and f"at {steps} steps" in res.stdout


def test_an_unwritable_or_full_output_is_one_line_and_leaves_nothing_truncated(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    res = _train([*TINY, "--timesteps", "256", "--out", str(blocker / "run")])
    assert res.returncode != 0 and _last_line(res).startswith("train.py: --out ") and "not writable" in _last_line(res)
    ev = subprocess.run([sys.executable, "evaluate.py", "--agents", "slip-pi", "--env", "HSBrakeFast-v0",
                         "--initial-speed", "20", "--rail", "dry", "--json", str(blocker / "e.json"), "--out",
                         str(tmp_path / "ev"), "--no-progress"], cwd=ROOT, env=ENV, capture_output=True, text=True,
                        timeout=300)
    assert ev.returncode != 0 and "--json's folder" in _last_line(ev) and "episodes" not in ev.stdout
    # a full disk at the final save (the model zip is larger than the limit, the checkpoints' folder is not)
    out = tmp_path / "run"
    res = _train([*TINY, "--timesteps", "256", "--out", str(out), "--set", "n_steps=64", "--set", "batch_size=64",
                  "--set", "n_envs=2", "--set", "checkpoint_freq=100000", "--set", "policy_kwargs={net_arch: [256, 256]}"],
                 limit_bytes=200_000)
    assert res.returncode != 0 and "no space left" in _last_line(res) and "\n" not in _last_line(res)
    assert not (out / "model.zip").exists() and not (out / "training.json").exists()
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]        # no temporary file left behind


def test_ctrl_c_during_an_evaluation_keeps_the_finished_episodes(tmp_path):
    out = tmp_path / "ev"
    proc = subprocess.Popen([sys.executable, "evaluate.py", "--agents", "slip-pi", "constant:9000", "--env",
                             "HSBrakeFast-v0", "--initial-speed", "20", "25", "30", "35", "40", "45", "50", "--rail",
                             "dry", "wet", "--jobs", "1", "--out", str(out), "--no-progress", "--no-figures"], cwd=ROOT,
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = out / "episodes.jsonl"
    deadline = time.time() + 300
    while (not log.exists() or len(log.read_text().splitlines()) < 2) and time.time() < deadline:
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130 and "interrupted after" in stderr and "Traceback" not in stderr
    kept = [json.loads(line) for line in log.read_text().splitlines()]
    saved = json.loads((out / "evaluation.json").read_text())
    assert 2 <= len(kept) < 28 and len(saved["episodes"]) == len(kept)


def test_truncated_model_normalisation_and_config_files_are_one_line_errors_naming_them(tmp_path):
    from agents.rl.loading import CorruptFileError, load, read_run_config
    from agents.rl.normalization import load_normalization

    out = tmp_path / "run"
    assert _train([*TINY, "--timesteps", "256", "--out", str(out), *TINY_SET]).returncode == 0
    model = out / "model.zip"
    data = model.read_bytes()
    model.write_bytes(data[: len(data) // 2])
    with pytest.raises(CorruptFileError, match="model.zip: corrupt or truncated model file"):
        load(out)
    norm = out / "vecnormalize.json"
    norm.write_text(norm.read_text()[:40])
    with pytest.raises(CorruptFileError, match="vecnormalize.json: not a normalisation file"):
        load_normalization(norm)
    (out / "config.yml").write_text("algo: ppo\nhyperparameters: [unclosed\n")
    with pytest.raises(CorruptFileError, match="config.yml: not a readable run config"):
        read_run_config(out / "config.yml")
    # the command lines say it in one line, also under python -O
    ev = subprocess.run([sys.executable, "-O", "evaluate.py", "--agents", str(out), "--env", "HSBrakeFast-v0",
                         "--out", str(tmp_path / "ev"), "--no-progress"], cwd=ROOT, env=ENV, capture_output=True,
                        text=True, timeout=300)
    assert ev.returncode != 0 and "config.yml: not a readable run config" in _last_line(ev)
    assert "Traceback" not in ev.stderr


class _Crafted:
    """A pickle that runs a shell command when loaded (what a run folder from someone else may hold)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_crafted_pickle_never_runs_without_trust_and_a_wrong_object_is_refused(tmp_path):
    from agents.rl.loading import UnsafeFileError, load
    from agents.rl.normalization import CorruptFileError, load_normalization

    out = tmp_path / "run"
    assert _train([*TINY, "--timesteps", "256", "--out", str(out), *TINY_SET]).returncode == 0
    marker = tmp_path / "pwned"
    (out / "vecnormalize.json").unlink()
    crafted = out / "vecnormalize.pkl"
    crafted.write_bytes(pickle.dumps(_Crafted(marker)))
    with pytest.raises(UnsafeFileError, match="runs code when loaded"):
        load(out)
    ev = subprocess.run([sys.executable, "evaluate.py", "--agents", str(out), "--env", "HSBrakeFast-v0",
                         "--initial-speed", "20", "--rail", "dry", "--out", str(tmp_path / "ev"), "--no-progress"],
                        cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300)
    assert ev.returncode != 0 and "runs code when loaded" in _last_line(ev)
    assert not marker.exists()
    # with trust the code runs (that is what trust means), but what it returns is refused: not a VecNormalize
    with pytest.warns(UserWarning, match="unpickling a trusted"), pytest.raises(CorruptFileError, match="not a VecNormalize"):
        load_normalization(crafted, trust=True)
    assert marker.exists()


def test_a_model_zip_with_an_unknown_pickled_entry_is_refused_without_trust(tmp_path):
    import zipfile

    from agents.rl.loading import UnsafeFileError, load

    out = tmp_path / "run"
    assert _train([*TINY, "--timesteps", "256", "--out", str(out), *TINY_SET]).returncode == 0
    model = out / "model.zip"
    with zipfile.ZipFile(model) as zf:
        members = {name: zf.read(name) for name in zf.namelist()}
    data = json.loads(members["data"])
    data["evil"] = {":type:": "<class 'x'>", ":serialized:": "gAWVAAAA"}
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(model, "w") as zf:
        for name, blob in members.items():
            zf.writestr(name, blob)
    with pytest.raises(UnsafeFileError, match=r"pickled entries \['evil'\]"):
        load(out)


def test_the_safe_loader_acts_exactly_as_sb3s_own_load(tmp_path):
    """Nothing unpickled, and the same actions as stable-baselines3's load (which unpickles the spaces and the
    policy class) on the same observations."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    from agents.rl.loading import load

    out = tmp_path / "run"
    assert _train([*TINY, "--timesteps", "256", "--out", str(out), *TINY_SET, "--set", "features=creep"]).returncode == 0
    agent = load(out)
    sb3 = PPO.load(out / "model.zip", device="cpu")
    rows = np.random.default_rng(0).normal(0.0, 1.0, (16, sb3.observation_space.shape[0])).astype(np.float32)
    assert np.array_equal(agent.model.predict(rows, deterministic=True)[0], sb3.predict(rows, deterministic=True)[0])
    assert agent.model.observation_space == sb3.observation_space and agent.model.action_space == sb3.action_space
    env = gym.make("HSBrakeFast-v0")
    obs, _ = env.reset(seed=0)
    assert env.action_space.contains(agent.bind(env).predict(obs)[0])


def test_the_search_cache_recomputes_a_corrupt_entry_and_concurrent_writers_lose_nothing(tmp_path, monkeypatch):
    import agents.baselines.controllers as controllers

    monkeypatch.setenv("HSBRAKE_CACHE", str(tmp_path / "cache"))
    calls = []

    def compute(v):
        return lambda: calls.append(v) or v

    assert controllers._disk_cached("demo.json", "k1", compute(1.5), True) == 1.5
    entry = tmp_path / "cache" / "demo" / "k1.json"
    assert json.loads(entry.read_text()) == {"value": 1.5}
    assert controllers._disk_cached("demo.json", "k1", compute(9.0), True) == 1.5 and calls == [1.5]
    for bad in ("[]", '{"value": "x"}', '{"value": NaN}', '{"val'):
        entry.write_text(bad)
        with pytest.warns(UserWarning, match="corrupt cache entry"):
            assert controllers._disk_cached("demo.json", "k1", compute(2.5), True) == 2.5
        assert json.loads(entry.read_text()) == {"value": 2.5}
    # two processes writing different keys at once: both keys are there afterwards
    code = ("import sys, agents.baselines.controllers as c\n"
            "for i in range(40):\n"
            "    c._disk_cached('demo.json', f'{sys.argv[1]}-{i}', lambda: float(i), True)\n")
    env = {**ENV, "HSBRAKE_CACHE": str(tmp_path / "cache")}
    procs = [subprocess.Popen([sys.executable, "-c", code, tag], cwd=ROOT, env=env) for tag in ("a", "b")]
    assert all(p.wait(timeout=300) == 0 for p in procs)
    keys = {p.stem for p in (tmp_path / "cache" / "demo").glob("*.json")}
    assert {f"{t}-{i}" for t in "ab" for i in range(40)} <= keys


def test_an_atomic_write_killed_halfway_leaves_the_old_file_whole(tmp_path):
    target = tmp_path / "result.json"
    target.write_text('{"old": true}')
    code = ("import os, signal, sys\n"
            "from brake_env.atomic_io import atomic_output\n"
            "with atomic_output(sys.argv[1]) as tmp:\n"
            "    open(tmp, 'w').write('{\"new\": ')\n"
            "    os.kill(os.getpid(), signal.SIGKILL)\n")
    res = subprocess.run([sys.executable, "-c", code, str(target)], cwd=ROOT, env=ENV, timeout=60)
    assert res.returncode == -signal.SIGKILL
    assert json.loads(target.read_text()) == {"old": True}


def test_a_run_stopped_before_its_test_score_gets_it_on_resume(tmp_path):
    out = tmp_path / "run"
    protocol = ["--set", "protocol={eval_freq: 256, env: HSBrakeFast-v0, validation: 1, test: 1}"]
    res = _train([*TINY, "--timesteps", "512", "--out", str(out), *TINY_SET, *protocol])
    assert res.returncode == 0 and (out / "test.json").exists(), res.stderr[-2000:]
    (out / "test.json").unlink()
    res = _train([*TINY, "--timesteps", "512", "--out", str(out), "--resume"])
    assert res.returncode == 0 and "test: 1 held-out episodes" in res.stdout and (out / "test.json").exists()
    res = _train([*TINY, "--timesteps", "512", "--out", str(out), "--resume"])
    assert "already trained" in res.stdout


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_output_folder_is_refused_in_one_line_before_any_work(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        res = _train([*TINY, "--timesteps", "256", "--out", str(folder / "run")])
        assert res.returncode != 0 and "not writable" in _last_line(res) and "permission denied" in _last_line(res)
    finally:
        folder.chmod(0o700)


def test_atomic_files_get_the_mode_an_ordinary_write_gives(tmp_path):
    from brake_env.atomic_io import atomic_write_text

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    atomic = atomic_write_text(tmp_path / "atomic.txt", "x")
    assert (atomic.stat().st_mode & 0o777) == (plain.stat().st_mode & 0o777)


def test_a_full_disk_at_the_end_of_an_evaluation_is_one_line_and_keeps_the_episodes(tmp_path):
    """The file-size limit lets the per-episode log through and stops the final JSON: one line, no truncated
    evaluation.json, and the finished episodes on disk."""
    import resource

    out = tmp_path / "ev"

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (2000, 2000))

    res = subprocess.run([sys.executable, "evaluate.py", "--agents", "slip-pi", "constant:9000", "--env",
                          "HSBrakeFast-v0", "--initial-speed", "20", "--rail", "dry", "--jobs", "1", "--out", str(out),
                          "--no-progress", "--no-figures"], cwd=ROOT, env=ENV, capture_output=True, text=True,
                         timeout=300, preexec_fn=limit)
    assert res.returncode != 0 and "no space left" in _last_line(res) and "evaluation.json" in _last_line(res)
    assert "Traceback" not in res.stderr and not (out / "evaluation.json").exists()
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 2
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
