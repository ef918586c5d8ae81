"""Where a tree's includes may come from: its own folder, the project's trees/, or folders the user allows.

A tree is often someone else's file; without this an ``include: /etc/passwd`` or ``../../x`` would
read whatever the user running it can read. Paths are compared after resolving symlinks, so a link
inside an allowed folder cannot point out of it.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from vexm_bt.errors import TreeError, VexmError

PROJECT_TREES = Path(__file__).resolve().parents[1] / "trees"


class IncludeRoots:
    """The folders (resolved) that a tree loaded from ``tree`` may include files from."""

    def __init__(self, tree: Path, allowed: Iterable[str | Path] = ()):
        self.roots = [os.path.realpath(Path(tree).parent), os.path.realpath(PROJECT_TREES)]
        for folder in allowed:
            if not Path(folder).is_dir():
                raise VexmError("--allow-include folder not found", source=str(folder), fix="give an existing folder")
            self.roots.append(os.path.realpath(folder))

    def check(self, file: Path, source: str, line: int) -> str:
        """The resolved path of ``file``, an include written in ``source`` at ``line``, if it lies inside a root."""
        real = os.path.realpath(file)  # non-strict: a symlink loop is left for the read to report
        if not any(os.path.commonpath([real, root]) == root for root in self.roots):
            raise TreeError(
                f"include {file} lies outside the folders includes may come from ({', '.join(self.roots[:2])})",
                source=source, line=line,
                fix="move the file into the tree's folder or trees/, or allow its folder with --allow-include DIR",
            )
        return real
