"""The README's commands name files that a plain clone has, and its PDDL-pair example (and cli.md's) runs."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

from vexm_bt.cli import EXIT_OK, main

ROOT = Path(__file__).resolve().parents[1]


def readme_commands(page: str = "README.md") -> list[list[str]]:
    """Every `vexm ...` line of a page's code blocks, split as a shell would, comments dropped."""
    blocks = re.findall(r"```[a-z]*\n(.*?)```", (ROOT / page).read_text(), re.S)
    lines = [line.strip() for block in blocks for line in block.splitlines()]
    commands = []
    for line in lines:
        for part in line.split("&&"):
            if part.strip().startswith("vexm "):  # YAML and diagrams are no shell words
                commands.append(shlex.split(part, comments=True)[1:])
    return commands


def test_every_file_a_readme_command_names_is_in_the_repository():
    commands = readme_commands()
    assert len(commands) >= 4
    named = [w for argv in commands for w in argv if re.search(r"\.(yaml|pddl)$", w)]
    assert named
    missing = [w for w in named if not (ROOT / w).is_file()]
    assert missing == [], missing


def test_the_readme_runs_a_pddl_pair_that_lies_in_the_repository(tmp_path):
    pairs = [argv for page in ("README.md", "docs/cli.md") for argv in readme_commands(page)
             if argv[:1] == ["run"] and "--domain" in argv]
    assert len(pairs) >= 2
    for argv in pairs:
        paths = [argv[argv.index(flag) + 1] for flag in ("--domain", "--problem")]
        assert all(not Path(p).is_absolute() and ".." not in Path(p).parts for p in paths), paths  # inside the clone
        absolute = [str(ROOT / w) if w in paths else w for w in argv]
        assert main([*absolute, "--rate", "0", "--quiet", "--log", str(tmp_path / "run")]) == EXIT_OK


def test_the_quickstarts_main_job_detects_its_fault_from_pixels_and_succeeds(tmp_path, capsys):
    """The README's first command: the bring task in the lab, checks by vision, its faults detected and recovered,
    and the goals held in the simulator's truth (not only as read)."""
    import json

    import pytest

    pytest.importorskip("pybullet")
    main_job = readme_commands()[0]  # the Quickstart's first command
    assert main_job[:2] == ["run", "trees/bring_object.yaml"] and "sim" in main_job and "--faults" in main_job
    code = main([*main_job, "--rate", "0", "--log", str(tmp_path / "run"), "--json"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == EXIT_OK and summary["success"] and summary["true_success"], summary["status"]
    assert summary["faults_injected"] >= 1
    assert summary["faults_detected"] == summary["faults_recovered"] == summary["faults_injected"]
