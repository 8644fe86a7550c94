"""Every snippet and command of the README runs as written: the Python blocks are executed in order,
and every command line of train.py, evaluate.py and the studies parses (templates filled in)."""

import re
import shlex
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks(lang, text=README):
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def test_the_python_snippets_run_in_order():
    namespace: dict = {}
    for block in _blocks("python"):
        exec(compile(block, "README.md", "exec"), namespace)
    import brake_env

    help_target = brake_env.env.HSBrakeEnv          # README: help(brake_env.env.HSBrakeEnv)
    assert "## Observation Space" in help_target.__doc__


def _command_lines():
    text = README.replace("\\\n", " ")
    lines = []
    for block in _blocks("bash", text) + re.findall(r"\n    (python [^\n]+)", text) + re.findall(r"`(python [^`]+)`", text):
        for line in block.splitlines():
            line = line.strip()
            for part in line.split("&&"):
                part = part.strip()
                if part.startswith("python ") and not part.startswith("python -m pytest"):
                    lines.append(part)
    return lines


def _fill(arg):
    return {"ppo|sac": "ppo", "N": "1000", "S": "0", "runs/NAME": "runs/x", "NAME": "table3", "DIR": "results",
            "ADDRESS": "local", "NAME=VALUE": "h1=0.9"}.get(arg, arg)


def test_every_command_line_parses():
    sys.path.insert(0, str(ROOT))
    import evaluate
    from agents.training.experiment import build_parser as train_parser
    from brake_env.studies.__main__ import build_parser

    seen = set()
    for line in _command_lines():
        args = [_fill(a) for a in shlex.split(line.replace("[", "").replace("]", "").replace("...", ""))]
        if args[1] == "train.py":
            train_parser().parse_args(args[2:])
        elif args[1] == "evaluate.py":
            evaluate.check_args(evaluate.parse_args(args[2:]))
        elif args[1:3] == ["-m", "brake_env.studies"]:
            build_parser().parse_args(args[3:])
        elif args[1:3] == ["-m", "agents.protocol.aggregate"]:
            from agents.protocol.aggregate import build_parser as aggregate_parser

            aggregate_parser().parse_args(args[3:])
        elif args[1:3] == ["-m", "agents.protocol.acceptance"]:
            from agents.protocol.acceptance import build_parser as goals_parser

            goals_parser().parse_args(args[3:])
        elif args[1:3] == ["-m", "agents.training.tuning"]:
            from agents.training.tuning import build_parser as tune_parser, parse_param

            for spec in tune_parser().parse_args(args[3:]).param:
                parse_param(spec)
        elif args[1:3] == ["-m", "agents.protocol.validation"]:
            from agents.protocol.validation import build_parser as protocol_parser
            from agents.registry import check_agent_name

            check_agent_name(protocol_parser().parse_args(args[3:]).agent)
        elif args[1:3] == ["-m", "agents.benchmark"]:
            from agents.benchmark import build_parser as benchmark_parser
            from agents.protocol.suites import get_suite

            get_suite(benchmark_parser().parse_args(args[3:]).suite)
        elif args[1:3] == ["-m", "agents.results"]:
            from agents.results import build_parser as results_parser

            results_parser().parse_args(args[3:])
        elif args[1:3] == ["-m", "agents.baselines.wsp_tuning"]:
            from agents.baselines.wsp_tuning import build_parser as wsp_tuning_parser

            wsp_tuning_parser().parse_args(args[3:])
        elif args[1:3] == ["-m", "agents.wsp_report"]:
            from agents.wsp_report import build_parser as wsp_report_parser

            wsp_report_parser().parse_args(args[3:])
        elif args[1:3] == ["-m", "agents.rl.normalization"]:
            assert "--trust" in args
        elif args[1].startswith("benchmarks/"):
            assert (ROOT / args[1]).exists(), line
        else:
            pytest.fail(f"README command not covered: {line}")
        seen.add(args[1])
    assert {"train.py", "evaluate.py", "-m"} <= seen




def test_the_readme_tables_are_the_generated_ones():
    """The comparison table is comparison_table() of the committed evaluation (what `python evaluate.py` writes to
    results/evaluate/comparison.md); the benchmark's block is tested in test_results.py."""
    import json

    from agents.protocol.evaluation import comparison_table

    evaluation = json.loads((ROOT / "docs" / "results" / "evaluation.json").read_text())
    table = (ROOT / "docs" / "results" / "comparison.md").read_text()
    assert comparison_table(evaluation["rows"]) == table
    assert table.strip() in README
