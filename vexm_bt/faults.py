"""Fault specs: ``noop:0.3,flip:0.3`` parsed into kind -> probability, with clear errors."""

from __future__ import annotations

from vexm_bt.errors import VexmError


def parse_fault_spec(spec: str | None, kinds: tuple[str, ...], option: str = "--faults") -> dict[str, float]:
    """Parse ``kind:P[,kind:P...]``; an empty spec or ``none`` means no faults."""
    if spec is None or spec.strip().lower() in ("", "none", "off"):
        return {}
    out: dict[str, float] = {}
    for part in spec.split(","):
        part = part.strip()
        kind, sep, value = part.partition(":")
        kind = kind.strip().lower()
        if kind not in kinds:
            raise VexmError(
                f"unknown fault kind {kind!r} in {option} {spec!r}",
                fix=f"use kind:P with kind one of {', '.join(kinds)}, e.g. {kinds[0]}:0.2",
            )
        try:
            probability = float(value) if sep else float("nan")
        except ValueError:
            probability = float("nan")
        if not 0.0 <= probability <= 1.0:
            raise VexmError(f"fault {part!r} in {option} needs a probability in [0, 1]", fix=f"write it as {kind}:0.2")
        if kind in out:
            raise VexmError(f"fault kind {kind!r} given twice in {option} {spec!r}", fix="give each kind once")
        out[kind] = probability
    return out
