"""One table of a report: its key (the --json name), its title and its rows."""

from __future__ import annotations

import dataclasses
from typing import Any


@dataclasses.dataclass
class Table:
    key: str
    title: str
    columns: list[str]
    rows: list[dict[str, Any]]
