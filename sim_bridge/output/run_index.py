"""``index.html`` of a run directory: the verdict, the metrics and the figures on one page; and
of a campaign's directory: its report.

A static page that opens from the file system (``file://``): no script, no network, the styles
inline and every link relative, so it still works once the directory is copied or archived.
"""

from __future__ import annotations

import html
import json
import os
import re
from pathlib import Path
from typing import Any, Iterable, Mapping

INDEX_NAME = "index.html"

#: The run's figures in reading order, with what each shows (docs/run-output.md).
FIGURES = (
    ("trajectories.png", "Tracks: each aircraft, its auxiliary point and its desired track"),
    ("separation.png", "Separation: the closest pair of aircraft and of auxiliary points against r and r^α"),
    ("tracking_error.png", "Tracking error: each aircraft's distance from its desired point"),
)

_SUMMARY = (  # metrics.json key, label, unit
    ("duration_s", "simulated time", "s"),
    ("n_vehicles", "aircraft", ""),
    ("min_vehicle_distance_m", "closest approach of two aircraft", "m"),
    ("min_vehicle_distance_time_s", "… at", "s"),
    ("min_vehicle_distance_pair", "… between", ""),
    ("min_aux_distance_m", "closest approach of two auxiliary points", "m"),
    ("separation_violations", "samples with a pair closer than r", ""),
    ("aux_violations", "samples with an auxiliary pair closer than r^α", ""),
    ("all_converged", "every aircraft on its track at the end", ""),
    ("wall_time_s", "wall time", "s"),
    ("realtime_factor", "simulated seconds per wall second", ""),
)
_VEHICLE_COLUMNS = (
    ("id", "id", ""),
    ("peak_tracking_error_m", "peak tracking error", "m"),
    ("final_tracking_error_m", "final tracking error", "m"),
    ("time_to_converge_s", "converged after", "s"),
    ("max_aux_offset_m", "largest |z − z^α|", "m"),
    ("r_b_m", "r_B", "m"),
    ("max_abs_turn_rate_rad_s", "largest |ω|", "rad/s"),
)
_FILES = ("metrics.json", "timeseries.csv", "faults.json", "logs")
_CAMPAIGN_FILES = ("campaign.json", "encounters.csv", "report.md", "encounters")

_STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 2em auto; max-width: 1100px; padding: 0 1em; color: #222; }
h1 { font-size: 1.5em; margin-bottom: .2em; }
.verdict { font-size: 1.15em; padding: .5em .8em; border-radius: 4px; }
.safe { background: #e3f4e1; } .unsafe { background: #fbe0de; }
table { border-collapse: collapse; margin: .5em 0 1.5em; }
th, td { padding: .2em .8em; border-bottom: 1px solid #ddd; text-align: left; }
td.n { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; border: 1px solid #ddd; }
code { font-size: .9em; white-space: pre-wrap; }
"""


def write_run_index(out_dir: str | os.PathLike, metrics: Mapping[str, Any]) -> Path:
    """Write ``index.html`` for the run in ``out_dir`` from its ``metrics`` and the files there."""
    out = Path(out_dir)
    params = metrics.get("params", {})
    body = [
        f"<h1>{_e(metrics.get('scenario', 'run'))}: {_e(metrics.get('mode', ''))} run</h1>",
        _verdict(metrics),
        "<h2>Summary</h2>",
        _table(("", "", ""), [(label, _value(metrics.get(key)), unit) for key, label, unit in _SUMMARY
                              if key in metrics], show_header=False),
        "<h2>Parameters</h2>",
        _table(("", "", ""), [(key, _value(value), _unit_of(key)) for key, value in params.items()], show_header=False),
        "<h2>Aircraft</h2>",
        _table(tuple(f"{label} ({unit})" if unit else label for _, label, unit in _VEHICLE_COLUMNS),
               [tuple(_value(v.get(key)) for key, _, _ in _VEHICLE_COLUMNS) for v in metrics.get("vehicles", [])]),
        _conflicts(metrics.get("conflicts", [])),
        *_figures(out),
        _files(out),
        _other(metrics),
    ]
    return _write_page(out, str(metrics.get("scenario", "run")), body)


def write_campaign_index(out_dir: str | os.PathLike, blocks: Iterable[tuple]) -> Path:
    """Write ``index.html`` for a campaign from its report's blocks
    (``sim_bridge.campaign.report.report_blocks``) and the files in ``out_dir``."""
    out = Path(out_dir)
    body, title = [], "campaign"
    for block in blocks:
        kind = block[0]
        if kind == "h1":
            title = block[1]
            body.append(f"<h1>{_inline(block[1])}</h1>")
        elif kind == "p":
            body.append(f"<p>{_inline(block[1])}</p>")
        elif kind == "table":
            body.append(_table(block[1], [(r[0], *(_inline(c) for c in r[1:])) for r in block[2]], escaped=True))
        elif kind == "img":
            body.append(f'<figure><img src="{_e(block[1])}" alt="{_e(block[2])}"></figure>')
        elif kind == "ul":
            body.append("<ul>" + "".join(f"<li>{_inline(item)}</li>" for item in block[1]) + "</ul>")
        else:
            raise ValueError(f"report block of unknown kind {kind!r}")
    body.append(_files(out, _CAMPAIGN_FILES))
    return _write_page(out, title, body)


def _write_page(out: Path, title: str, body: Iterable[str]) -> Path:
    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_e(title)}</title><style>{_STYLE}</style></head>\n<body>\n"
            + "\n".join(part for part in body if part) + "\n</body></html>\n")
    path = out / INDEX_NAME
    path.write_text(page, encoding="utf-8")
    return path


def _inline(text: Any) -> str:
    """Escaped text with its ``**bold**`` and `code` spans."""
    escaped = _e(text)
    escaped = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", escaped)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", escaped)


def _verdict(metrics: Mapping[str, Any]) -> str:
    r_m = metrics.get("params", {}).get("r_m")
    closest = metrics.get("min_vehicle_distance_m")
    violations = metrics.get("separation_violations", 0)
    if violations:
        return (f'<p class="verdict unsafe">Separation violated: {violations} samples with two aircraft closer '
                f"than r = {_value(r_m)} m (closest {_value(closest)} m).</p>")
    if closest is None:
        return '<p class="verdict safe">Fewer than two aircraft: no separation to keep.</p>'
    return (f'<p class="verdict safe">Separation kept: the closest two aircraft came was {_value(closest)} m, '
            f"against r = {_value(r_m)} m.</p>")


def _conflicts(conflicts: list) -> str:
    if not conflicts:
        return "<h2>Conflicts</h2><p>No auxiliary pair came closer than h^α.</p>"
    rows = [(_value(c.get("start_s")), _value(c.get("end_s"))) for c in conflicts]
    n = len(conflicts)
    return (f"<h2>Conflicts</h2><p>{n} interval{'' if n == 1 else 's'} with an auxiliary pair closer than h^α.</p>"
            + _table(("from (s)", "to (s)"), rows))


def _figures(out: Path) -> list[str]:
    known = [(name, caption) for name, caption in FIGURES if (out / name).is_file()]
    named = {name for name, _ in FIGURES}
    others = [(p.name, p.stem.replace("_", " ")) for p in sorted(out.glob("*.png")) if p.name not in named]
    if not known and not others:
        return ["<h2>Figures</h2><p>No figures in this run (written with <code>--no-plots</code>).</p>"]
    return ["<h2>Figures</h2>", *(f'<figure><img src="{_e(name)}" alt="{_e(caption)}">'
                                  f"<figcaption>{_e(caption)}</figcaption></figure>" for name, caption in known + others)]


def _files(out: Path, names: tuple[str, ...] = _FILES) -> str:
    present = [name for name in names if (out / name).exists()]
    links = ", ".join(f'<a href="{_e(n)}{"/" if (out / n).is_dir() else ""}">{_e(n)}</a>' for n in present)
    return f"<h2>Files</h2><p>{links}</p>" if present else ""


def _other(metrics: Mapping[str, Any]) -> str:
    """What the summary does not show (radio statistics, autopilot, processes, ...), as JSON."""
    shown = {key for key, _, _ in _SUMMARY} | {"params", "vehicles", "conflicts", "schema", "scenario", "mode"}
    rest = {key: value for key, value in metrics.items() if key not in shown}
    if not rest:
        return ""
    rows = [(key, f"<code>{_e(json.dumps(value))}</code>" if isinstance(value, (dict, list)) else _value(value))
            for key, value in rest.items()]
    return "<h2>Everything else in metrics.json</h2>" + _table(("", ""), rows, show_header=False, escaped=True)


def _table(columns: tuple[str, ...], rows: Iterable[tuple], *, show_header: bool = True, escaped: bool = False) -> str:
    """Rows of cells; with ``escaped``, every cell but the first is already HTML."""
    head = "<tr>" + "".join(f"<th>{_e(c)}</th>" for c in columns) + "</tr>" if show_header else ""
    body = []
    for row in rows:
        cells = []
        for i, cell in enumerate(row):
            text = str(cell) if escaped and i > 0 else _e(cell)
            cls = ' class="n"' if _numeric(cell) else ""
            cells.append(f"<td{cls}>{text}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return "<table>" + head + "".join(body) + "</table>"


def _value(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return ", ".join(_value(v) for v in value)
    return str(value)


def _unit_of(key: str) -> str:
    for suffix, unit in (("_rad_s", "rad/s"), ("_m", "m"), ("_s", "s")):
        if key.endswith(suffix):
            return unit
    return ""


def _numeric(cell: Any) -> bool:
    try:
        float(str(cell))
    except ValueError:
        return False
    return True


def _e(value: Any) -> str:
    return html.escape(str(value))
