"""The project speaks of the product: no text in it (README, docs, code, comments, configs, file and module
names) names the rounds of work in which things were done, issues by number, or who measured what."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUFFIXES = {".py", ".md", ".yml", ".yaml", ".toml", ".txt", ".cfg", ".ini", ".json"}
SKIP = {".git", "__pycache__", "runs", "results", "build", "dist", ".venv", ".pytest_cache"}

PROCESS_TALK = [
    (re.compile(r"\bsessions?\b", re.I), "a round of work ('session')"),
    (re.compile(r"\brounds? of work\b", re.I), "a round of work"),
    (re.compile(r"\b(?:issues?|tickets?|tasks?) ?#?\d+", re.I), "an issue by number"),
    (re.compile(r"(?<![\w.'`])I (?:did|would|ran|kept|measured|think|found|tried|left|chose|checked|added|used|saw|"
                r"noticed|decided|have|had|am|was|could|can|will|also|say|stopped|believe|expect|wrote|made|fixed|"
                r"moved|consider|reran|started)\b"), "who did it ('I ...')"),
    (re.compile(r"\bwe (?:did|measured|ran|tried|found|decided|chose|kept|saw|noticed)\b", re.I), "who did it ('we ...')"),
]
ALLOWED = [re.compile(r"""scope=["']session["']""")]      # pytest's fixture scope


def _project_files():
    for path in sorted(ROOT.rglob("*")):
        rel = path.relative_to(ROOT)
        if any(part in SKIP or part.endswith(".egg-info") for part in rel.parts):
            continue
        if rel == Path(__file__).resolve().relative_to(ROOT):
            continue                                           # this file spells the patterns out
        if path.is_file() and (path.suffix in SUFFIXES or rel.as_posix() == ".ci/run"):
            yield rel, path


def _hits(text: str) -> list[str]:
    for allowed in ALLOWED:
        text = allowed.sub("", text)
    out = []
    for pattern, what in PROCESS_TALK:
        for m in pattern.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            out.append(f"line {line}: {what}: {m.group(0)!r}")
    return out


def test_the_patterns_catch_process_talk_and_pass_product_text():
    assert _hits("measured in session 21") and _hits("Issue 8's goal") and _hits("I did not find what changed")
    assert _hits("the next round of work") and _hits("we measured 5 us")
    assert not _hits('@pytest.fixture(scope="session")\nI = np.eye(3)\nthe moment of inertia I of a wheel\n'
                     "version 1.2 (2026-12-19): the test IQM, reissued")


def test_no_project_text_speaks_of_the_work_instead_of_the_product():
    found = []
    for rel, path in _project_files():
        if re.search(r"(?:issue|session|task)[_-]?\d", rel.as_posix(), re.I):
            found.append(f"{rel}: a file named after the work")
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        found += [f"{rel} {hit}" for hit in _hits(text)]
    assert not found, "\n".join(found[:40])
