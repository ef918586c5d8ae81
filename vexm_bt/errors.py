"""One exception base for user errors: the CLI prints them as one line and exits 2."""

from __future__ import annotations


class VexmError(Exception):
    """Bad input or configuration: one line that names the file, the place and the fix."""

    def __init__(self, message: str, *, source: str | None = None, line: int | None = None, fix: str | None = None):
        self.message = message
        self.source = source
        self.line = line
        self.fix = fix
        super().__init__(self.render())

    def render(self) -> str:
        where = ""
        if self.source:
            where = f"{self.source}:{self.line}: " if self.line else f"{self.source}: "
        fix = f" (fix: {self.fix})" if self.fix else ""
        return f"{where}{self.message}{fix}"

    def __reduce__(self):
        # keeps source, line and fix when the error crosses a process (the planner's child process)
        return _rebuild, (type(self), self.message, self.source, self.line, self.fix)


def _rebuild(cls: type[VexmError], message: str, source: str | None, line: int | None, fix: str | None) -> VexmError:
    return cls(message, source=source, line=line, fix=fix)


class PlanningError(VexmError):
    """The planner could not produce a plan (unsolvable, unsupported feature, timeout)."""


class TaskError(VexmError):
    """A task sentence could not be mapped to goals."""


class TreeError(VexmError):
    """A YAML task tree is malformed."""


class DriverError(VexmError):
    """A device failed, replied garbage, timed out or went away."""


class ModelFileError(VexmError):
    """A model file is missing, corrupt or does not match what the code expects."""
