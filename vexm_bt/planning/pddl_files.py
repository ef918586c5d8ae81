"""Read a PDDL domain and problem as text, and check that the problem is written for that domain."""

from __future__ import annotations

import re
from pathlib import Path

from vexm_bt.errors import VexmError
from vexm_bt.textfiles import read_text

_COMMENT = re.compile(r";[^\n]*")  # removed up to the newline, so line numbers stay
_DOMAIN_NAME = re.compile(r"\(\s*define\s*\(\s*domain\s+([^\s()]+)", re.IGNORECASE)
_PROBLEM_DOMAIN = re.compile(r"\(\s*:domain\s+([^\s()]+)", re.IGNORECASE)


def read_pair(domain: Path, problem: Path) -> tuple[str, str]:
    """The texts of both files (bounded, strict UTF-8); a VexmError when the problem names another domain."""
    domain_text = read_text(domain, "PDDL domain file", missing_fix="give the path of an existing PDDL file")
    problem_text = read_text(problem, "PDDL problem file", missing_fix="give the path of an existing PDDL file")
    check_same_domain(domain_text, problem_text, domain, problem)
    return domain_text, problem_text


def check_same_domain(domain_text: str, problem_text: str, domain: Path, problem: Path) -> None:
    """PDDL names are case-insensitive; a file without a name is left to the parser to report."""
    defined = _DOMAIN_NAME.search(_COMMENT.sub("", domain_text))
    wanted_text = _COMMENT.sub("", problem_text)
    wanted = _PROBLEM_DOMAIN.search(wanted_text)
    if defined is None or wanted is None or defined.group(1).lower() == wanted.group(1).lower():
        return
    raise VexmError(
        f"the problem is for domain {wanted.group(1)!r}, but {domain} defines domain {defined.group(1)!r}",
        source=str(problem),
        line=wanted_text.count("\n", 0, wanted.start()) + 1,
        fix="give the domain file this problem was written for, or correct the problem's :domain",
    )
