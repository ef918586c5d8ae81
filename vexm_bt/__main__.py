"""The ``vexm`` console entry point (also ``python -m vexm_bt``): Ctrl-C at any moment is one line and exit 130.

Nothing heavy is imported before the ``try``: the command line's modules (and through them torch,
unified-planning) load inside it, so an interrupt while they load is caught like any other.
"""

from __future__ import annotations

import sys

EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for Ctrl-C
_PLANNING_COMMANDS = frozenset({"plan", "tree", "run"})


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        if argv and argv[0] in _PLANNING_COMMANDS and "-h" not in argv and "--help" not in argv:
            from vexm_bt.planning import remote

            remote.start()  # the planner's child process imports while this one does
        from vexm_bt import cli

        return cli.main(argv)
    except KeyboardInterrupt:
        print("vexm: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
