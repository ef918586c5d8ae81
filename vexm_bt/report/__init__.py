"""``vexm report DIR``: an experiment folder's tables on stdout, PNG figures and one self-contained HTML page.

The numbers come from :mod:`vexm_bt.report.stats`, the figures from :mod:`vexm_bt.report.figures`;
this module lays them out: text tables, ``DIR/figures/*.png`` and ``DIR/report.html`` with every
image inlined as base64 (one file to mail or archive), plus a strip of mental maps from one
episode with a recovery, when an episode wrote them (``--checks vision``).
"""

from __future__ import annotations

import base64
import dataclasses
import html
import json
from pathlib import Path
from typing import Any

from vexm_bt.errors import VexmError
from vexm_bt.report.monitor import monitor_tables
from vexm_bt.report.stats import Table, compute

MAX_MAPS = 10  # mental maps in the strip


@dataclasses.dataclass
class Report:
    text: str  # the tables, as printed
    numbers: dict[str, Any]  # totals and every table's rows (vexm report --json)
    figures: dict[str, Path]
    html: Path


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3f}".rstrip("0").rstrip(".")  # 0.6667 -> 0.667, 1.0 -> 1
    return str(value)


def format_table(table: Table) -> str:
    cells = [[_cell(r.get(c)) for c in table.columns] for r in table.rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(table.columns)]
    line = "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(table.columns, widths)))
    body = ["  ".join(v.ljust(w) if i == 0 else v.rjust(w) for i, (v, w) in enumerate(zip(row, widths))) for row in cells]
    return "\n".join([table.title, line, *body] if body else [table.title, line, "(none)"])


def format_totals(totals: dict[str, Any], config: dict[str, Any] | None) -> str:
    head = ""
    if config:
        head = (f"experiment: task {config.get('task')}, {config.get('episodes')} episodes, seeds {config.get('seeds')}, "
                f"faults {config.get('faults')} (share of episodes, once each), checks {config.get('checks')}\n")
    return head + (
        f"{totals['episodes']} episodes finished: success {totals['successes']}/{totals['episodes']} ({totals['success_rate']:.1%}), "
        f"faults injected {totals['faults_injected']}, detected {totals['faults_detected']}, recovered {totals['recoveries']}, "
        f"false alarms {totals['false_alarms']}, mean task {totals['mean_task_s']:.2f} s")


def _png_data(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _html_table(table: Table) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in table.columns)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(_cell(r.get(c)))}</td>" for c in table.columns) + "</tr>" for r in table.rows)
    return f"<h3>{html.escape(table.title)}</h3><table><tr>{head}</tr>{rows}</table>"


def mental_map_strip(folder: Path, records: list[dict[str, Any]]) -> tuple[str | None, list[Path]]:
    """(episode id, up to MAX_MAPS map files, spread over the run) of the first episode with a recovered
    fault that wrote mental maps; failing that, the first with a detected failure."""
    ordered = sorted(records, key=lambda r: r.get("index", 0))
    for r in [r for r in ordered if r["summary"].get("faults_recovered")] + [r for r in ordered if r["summary"].get("failures_detected")]:
        maps = sorted(p for p in (folder / "episodes" / r["episode"] / "mental_maps").glob("*.png") if p.is_file())
        if maps:
            step = max(1, len(maps) // MAX_MAPS)
            return r["episode"], maps[::step][:MAX_MAPS]
    return None, []


def render_html(title: str, totals_text: str, tables: list[Table], figures: dict[str, Path], strip: tuple[str | None, list[Path]]) -> str:
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>"
             # the totals are long lines: wrapped, not run off the right edge; so are long titles and wide figures
             "body{font-family:sans-serif;margin:2em;max-width:1200px}pre{white-space:pre-wrap;overflow-wrap:anywhere}"
             "h1{overflow-wrap:anywhere}figure img{max-width:100%}table{border-collapse:collapse;margin-bottom:1em}"
             "td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}td:first-child,th:first-child{text-align:left}"
             ".strip{display:flex;gap:6px;overflow-x:auto}.strip figure{margin:0;font-size:11px}.strip img{height:160px}"
             "</style></head><body>", f"<h1>{html.escape(title)}</h1><pre>{html.escape(totals_text)}</pre><h2>Figures</h2>"]
    for name, path in figures.items():
        parts.append(f"<figure><img alt='{name}' src='{_png_data(path)}'><figcaption>{name.replace('_', ' ')}</figcaption></figure>")
    episode, maps = strip
    parts.append("<h2>Mental maps</h2>")
    if maps:
        parts.append(f"<p>episode {html.escape(episode)}, a run with a recovery</p><div class='strip'>")
        parts += [f"<figure><img alt='{p.name}' src='{_png_data(p)}'><figcaption>{html.escape(p.stem)}</figcaption></figure>" for p in maps]
        parts.append("</div>")
    else:
        parts.append("<p>no episode with a recovery wrote mental maps (they are written with --checks vision)</p>")
    parts.append("<h2>Tables</h2>")
    parts += [_html_table(t) for t in tables]
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(folder: Path) -> Report:
    from vexm_bt.experiment.results import read_results
    from vexm_bt.report.figures import draw_all

    totals, tables, raw = compute(folder)
    config_path = folder / "experiment.json"
    try:
        config = json.loads(config_path.read_text(encoding="utf-8")) if config_path.is_file() else None
    except (OSError, ValueError, RecursionError):
        config = None  # the report does not need it: only the title uses it
    if not isinstance(config, dict):
        config = None  # the same for one of the wrong shape (a list, a number)
    by_key = {t.key: t for t in tables}
    shown = tables + monitor_tables(raw["monitor_quality"])  # their numbers go to --json as one block, not as rows
    out = folder / "figures"
    page = folder / "report.html"
    try:
        out.mkdir(exist_ok=True)
        figures = draw_all(by_key, raw, out)
        totals_text = format_totals(totals, config)
        title = f"vexm experiment {folder.name}" + (f" ({config.get('task')})" if config else "")
        strip = mental_map_strip(folder, read_results(folder))
        page.write_text(render_html(title, totals_text, shown, figures, strip), encoding="utf-8")
    except OSError as exc:  # figures/ or report.html is a file or a folder in the way, or the folder is read-only
        raise VexmError(f"cannot write the report: {exc.strerror or exc}", source=str(exc.filename or folder),
                        fix="make the folder writable and remove what is in the way of figures/ and report.html") from None
    text = "\n\n".join([totals_text, *(format_table(t) for t in shown)])
    numbers = {"totals": totals, **{t.key: t.rows for t in tables}, "monitor_quality": raw["monitor_quality"]}
    return Report(text, numbers, figures, page)
