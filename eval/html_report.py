"""``results.html``: an evaluation's results as one self-contained HTML page.

The page opens offline, from the run's folder or anywhere it is copied to: its stylesheet and
script are inline, every PNG of the folder (the figures, a sweep's success maps) is embedded as a
``data:image/png`` image and every MP4 up to :data:`MAX_EMBEDDED_VIDEO_BYTES` as a
``data:video/mp4`` video (a larger one is linked, relative to the page).  It shows the run's
title, its summary (the ``results.json`` keys that :func:`eval.harness._results_document`
documents; a key that an older run or a phase env's run lacks is left out), the figures, the
videos and a table of the episodes, sortable by a click on a column header.

The table's sort can also be given in the page's address: ``results.html#sort=sim_time_s:desc``
(a record key, then ``asc`` or ``desc``); a click on a header writes it there.
"""

from __future__ import annotations

import base64
import html
import math
import re
import urllib.parse
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from eval.output import RESULTS_HTML, atomic_write_text
from eval.report import ESTIMATION_ROWS

__all__ = ["EPISODE_COLUMNS", "MAX_EMBEDDED_VIDEO_BYTES", "results_html", "write_results_html"]

#: The largest MP4 embedded in the page (bytes); a larger one is linked instead.
MAX_EMBEDDED_VIDEO_BYTES = 20 * 2**20

#: The episode table's columns: (record key, header, numeric, decimals).
EPISODE_COLUMNS: tuple[tuple[str, str, bool, int], ...] = (
    ("seed", "seed", True, 0),
    ("outcome", "outcome", False, 0),
    ("termination", "termination", False, 0),
    ("is_success", "success", False, 0),
    ("correct_outcome", "correct outcome", False, 0),
    ("final_phase", "final phase", False, 0),
    ("door_yaw_error_deg", "door yaw error (deg)", True, 2),
    ("handle_error_mm", "handle error (mm)", True, 1),
    ("peak_tool_force_n", "peak tool force (N)", True, 1),
    ("sim_time_s", "simulated time (s)", True, 2),
)

#: What stands for a missing value.
MISSING = "\u2013"
_NUMERIC_CELL = re.compile(r"-?\d+(\.\d+)?( %| s)?")

_STYLE = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d2329;
  margin: 0 auto; max-width: 1180px; padding: 1.2em 1.5em 3em; background: #fff; }
h1 { font-size: 1.5em; margin: 0.2em 0 0.3em; }
h2 { font-size: 1.2em; margin: 1.6em 0 0.5em; border-bottom: 1px solid #d0d7de; padding-bottom: 0.2em; }
h3 { font-size: 1.02em; margin: 1.1em 0 0.4em; }
p.meta { color: #57606a; margin: 0 0 1em; }
table { border-collapse: collapse; margin: 0.3em 0 0.8em; }
th, td { border: 1px solid #d0d7de; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f3f5f7; font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.missing { color: #8c959f; text-align: center; }
table.summary td { text-align: left; }
.grid { display: flex; flex-wrap: wrap; gap: 0 2.5em; }
figure { margin: 0.6em 0 1.2em; }
figure img, figure video { max-width: 100%; height: auto; border: 1px solid #d0d7de; }
figcaption { color: #57606a; font-size: 0.9em; margin-top: 0.2em; }
p.note { background: #fff8c5; border: 1px solid #d4a72c; padding: 0.4em 0.7em; }
div.scroll { overflow-x: auto; }
#episodes { font-size: 0.92em; }
#episodes th { padding: 0; vertical-align: bottom; }
#episodes th button { font: inherit; font-weight: 600; background: none; border: 0; cursor: pointer;
  padding: 0.25em 1.2em 0.25em 0.5em; width: 100%; text-align: left; color: inherit; }
#episodes th[aria-sort="ascending"] button::after { content: " \\25B2"; font-size: 0.75em; }
#episodes th[aria-sort="descending"] button::after { content: " \\25BC"; font-size: 0.75em; }
#episodes tbody tr:nth-child(even) { background: #f8f9fa; }
#episodes tbody tr:hover { background: #eef4ff; }
footer { margin-top: 2.5em; color: #57606a; font-size: 0.88em; }
"""

# The episode table's sort: a click on a header sorts by its column (numbers as numbers, the rest
# as text; a second click turns the order round; missing values last), ``#sort=key:dir`` in the
# address applies on load.  ``data-ready="1"`` on <body> says the script ran to its end, and
# ``data-js-error`` carries the message of an error it met (the browser test reads both).
_SCRIPT = """
(function () {
  "use strict";
  function cellValue(row, col, numeric) {
    var v = row.cells[col].getAttribute("data-value");
    if (v === null || v === "") { return null; }
    if (!numeric) { return v; }
    var x = parseFloat(v);
    return isNaN(x) ? null : x;
  }
  function compare(x, y, numeric) {
    if (numeric) { return x - y; }
    return x < y ? -1 : (x > y ? 1 : 0);
  }
  function sortTable(table, key, dir) {
    var headers = table.tHead.rows[0].cells;
    var col = -1;
    for (var i = 0; i < headers.length; i++) {
      if (headers[i].getAttribute("data-key") === key) { col = i; }
    }
    if (col < 0) { return false; }
    var numeric = headers[col].getAttribute("data-type") === "num";
    var sign = dir === "desc" ? -1 : 1;
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = cellValue(a, col, numeric);
      var y = cellValue(b, col, numeric);
      if (x === null || y === null) {
        if (x !== y) { return x === null ? 1 : -1; }
      } else {
        var c = compare(x, y, numeric);
        if (c !== 0) { return sign * c; }
      }
      return Number(a.getAttribute("data-index")) - Number(b.getAttribute("data-index"));
    });
    for (var j = 0; j < rows.length; j++) { body.appendChild(rows[j]); }
    for (var k = 0; k < headers.length; k++) {
      if (k === col) {
        headers[k].setAttribute("aria-sort", dir === "desc" ? "descending" : "ascending");
      } else {
        headers[k].removeAttribute("aria-sort");
      }
    }
    table.setAttribute("data-sort", key + ":" + (dir === "desc" ? "desc" : "asc"));
    return true;
  }
  function sortFromHash(table) {
    var m = /(?:^#|&)sort=([A-Za-z0-9_]+)(?::(asc|desc))?/.exec(window.location.hash);
    if (m) { sortTable(table, m[1], m[2] || "asc"); }
  }
  function onHeaderClick(table, th) {
    return function () {
      var key = th.getAttribute("data-key");
      var dir = th.getAttribute("aria-sort") === "ascending" ? "desc" : "asc";
      sortTable(table, key, dir);
      try {
        window.history.replaceState(null, "", "#sort=" + key + ":" + dir);
      } catch (e) {
        /* an address that cannot be rewritten: the table is sorted all the same */
      }
    };
  }
  function init() {
    try {
      var table = document.getElementById("episodes");
      if (table && table.tHead && table.tBodies.length) {
        var headers = table.tHead.rows[0].cells;
        for (var i = 0; i < headers.length; i++) {
          headers[i].addEventListener("click", onHeaderClick(table, headers[i]));
        }
        sortFromHash(table);
        window.addEventListener("hashchange", function () { sortFromHash(table); });
      }
      document.body.setAttribute("data-ready", "1");
    } catch (e) {
      document.body.setAttribute("data-js-error", String((e && e.message) || e));
    }
  }
  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", init);
  } else {
    init();
  }
})();
"""


def _esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _number(value: Any) -> float | None:
    """``value`` as a finite float, or None (a missing value, a non-number, NaN or infinity)."""
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return None
    f = float(value)
    return f if math.isfinite(f) else None


def _fmt(value: Any, digits: int = 2) -> str:
    """``value`` as escaped text: numbers with ``digits`` decimals, yes/no, en dash for None."""
    if value is None:
        return MISSING
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}" if math.isfinite(value) else MISSING
    return _esc(value)


def _table(header: Sequence[str], rows: Iterable[Sequence[str]], cls: str = "") -> str:
    """A table from escaped cell HTML; cells that read as numbers are right-aligned."""
    attr = f' class="{cls}"' if cls else ""
    head = "".join(f'<th scope="col">{h}</th>' for h in header)
    body = []
    for row in rows:
        cells = []
        for c in row:
            if c == MISSING:
                cells.append(f'<td class="missing">{c}</td>')
            elif _NUMERIC_CELL.fullmatch(c):
                cells.append(f'<td class="num">{c}</td>')
            else:
                cells.append(f"<td>{c}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table{attr}><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _rate(results: Mapping[str, Any], rate_key: str, count_key: str, ci_key: str) -> str | None:
    """``rate % (k/n), 95 % Wilson CI [lo, hi] %`` from the results' keys, or None without the rate."""
    rate = _number(results.get(rate_key))
    if rate is None:
        return None
    text = f"{100 * rate:.1f} %"
    k, n = results.get(count_key), results.get("episodes")
    if k is not None and n is not None:
        text += f" ({_esc(k)}/{_esc(n)})"
    ci = results.get(ci_key)
    if isinstance(ci, Sequence) and len(ci) == 2 and all(_number(v) is not None for v in ci):
        lo, hi = (100 * float(v) for v in ci)
        text += f", 95 % Wilson CI [{lo:.1f}, {hi:.1f}] %"
    return text


def _stat(results: Mapping[str, Any], key: str, field: str) -> Any:
    stats = results.get(key)
    return stats.get(field) if isinstance(stats, Mapping) else None


def _title(results: Mapping[str, Any]) -> tuple[str, str]:
    """The page's title (plain text) and the line under it (escaped HTML)."""
    policy, suite = results.get("policy", "?"), results.get("suite", "?")
    title = f"hexdoor evaluation: {policy} on the {suite} suite"
    if results.get("env_id"):
        title += f" of {results['env_id']}"
    meta = []
    if results.get("episodes") is not None:
        meta.append(f"{_esc(results['episodes'])} episodes")
    seeds = results.get("seeds")
    if isinstance(seeds, Sequence) and len(seeds) == 2:
        meta.append(f"seeds {_esc(seeds[0])}\u2013{_esc(seeds[1])}")
    if results.get("max_steps") is not None:
        meta.append(f"at most {_esc(results['max_steps'])} steps each")
    if results.get("workers") is not None:
        meta.append(f"{_esc(results['workers'])} worker(s)")
    return title, ", ".join(meta) + ("." if meta else "")


def _summary(results: Mapping[str, Any]) -> str:
    """The summary table: rates, crashes, times (only the rows whose keys the results have)."""
    rows: list[tuple[str, str | None]] = [
        ("success rate", _rate(results, "success_rate", "successes", "success_ci95")),
        (
            "correct-outcome rate (success, or a safe stop on a door the robot cannot open)",
            _rate(results, "correct_outcome_rate", "correct_outcomes", "correct_outcome_ci95"),
        ),
        ("crashes", _fmt(results["crashes"]) if "crashes" in results else None),
    ]
    for key, label in (
        ("sim_time_s", "median simulated time per episode"),
        ("success_sim_time_s", "median simulated time of the successful episodes"),
        ("wall_time_s", "median wall time per episode"),
    ):
        if isinstance(results.get(key), Mapping):
            median = _fmt(_stat(results, key, "median"))
            rows.append((label, median + (" s" if median != MISSING else "")))
    for key, label, unit, digits in (
        ("realtime_factor", "real-time factor (total sim / total episode wall time)", "", 2),
        ("total_wall_time_s", "total wall time (all workers)", " s", 1),
        ("throughput_sim_s_per_wall_s", "throughput (sim s per wall s, all workers)", "", 2),
    ):
        if key in results:
            value = _fmt(results[key], digits)
            rows.append((label, value + (unit if value != MISSING else "")))
    shown = [(label, value) for label, value in rows if value is not None]
    if not shown:
        return ""
    return _table(["metric", "value"], shown, "summary")


def _counts(title: str, counts: Any, total: Any) -> str:
    """A count table (``{name: episodes}``) with each share of ``total``; empty without the key."""
    if not isinstance(counts, Mapping):
        return ""
    head = f"<h3>{_esc(title)}</h3>"
    if not counts:
        return f"<div>{head}<p>none</p></div>"
    total_n = _number(total)
    if total_n is None:
        total_n = float(sum(v for v in counts.values() if _number(v) is not None))
    rows = [
        [_esc(k), _fmt(v), f"{100 * v / total_n:.1f} %" if total_n and _number(v) is not None else MISSING]
        for k, v in counts.items()
    ]
    return f"<div>{head}{_table(['', 'episodes', 'share'], rows)}</div>"


def _outcomes(results: Mapping[str, Any]) -> str:
    parts = [
        _counts("All episodes by outcome", results.get("outcomes"), results.get("episodes")),
        _counts(
            "Failures by phase (the phase the policy ended in)",
            results.get("failures_by_phase"),
            results.get("failures"),
        ),
        _counts("Failures by termination", results.get("failures_by_termination"), results.get("failures")),
    ]
    body = "".join(parts)
    if not body:
        return ""
    definition = results.get("failure_definition")
    note = f"<p>A failure is {_esc(definition)}.</p>" if definition else ""
    return f'<h2>Outcomes</h2><div class="grid">{body}</div>{note}'


def _estimation(results: Mapping[str, Any]) -> str:
    """Estimation errors (mean, median, max, n) and the peak tool force (median, max, n)."""
    rows = []
    for key, label in ESTIMATION_ROWS:
        if isinstance(results.get(key), Mapping):
            rows.append([label, *(_fmt(_stat(results, key, f)) for f in ("mean", "median", "max", "n"))])
    if not rows:
        return ""
    out = "<h2>Estimation accuracy and forces</h2>" + _table(["quantity", "mean", "median", "max", "n"], rows)
    by_phase = results.get("peak_tool_force_by_phase_n")
    if isinstance(by_phase, Mapping) and by_phase:
        times = results.get("sim_time_by_phase_s")
        times = times if isinstance(times, Mapping) else {}
        phase_rows = []
        for phase, s in by_phase.items():
            t = times.get(phase)
            time_cells = [_fmt(t.get(f) if isinstance(t, Mapping) else None) for f in ("median", "max")]
            force_cells = [_fmt(s.get(f) if isinstance(s, Mapping) else None) for f in ("median", "max", "n")]
            phase_rows.append([_esc(phase), *time_cells, *force_cells])
        out += "<h3>By phase: simulated time (s) and peak tool force (N)</h3>" + _table(
            ["phase", "time median", "time max", "peak median", "peak max", "episodes"], phase_rows
        )
    return out


def _files_in(out_dir: Path, suffix: str, files: Any) -> list[Path]:
    """The ``*suffix`` files of ``out_dir`` (not hidden temp files): those ``files`` names first."""
    if not out_dir.is_dir():
        return []
    found = {
        p.name: p for p in out_dir.iterdir() if p.suffix.lower() == suffix and not p.name.startswith(".")
    }
    named = [str(v) for v in files.values()] if isinstance(files, Mapping) else []
    first = [found[name] for name in named if name in found]
    return first + sorted((p for p in found.values() if p not in first), key=lambda p: p.name)


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _figures(out_dir: Path, files: Any) -> str:
    """Every PNG of ``out_dir``, embedded, each with its file name as the caption."""
    pngs = _files_in(out_dir, ".png", files)
    if not pngs:
        return "<h2>Figures</h2><p>No figures in this folder.</p>"
    parts = [
        f'<figure class="figure"><img src="{_data_uri(p, "image/png")}" alt="{_esc(p.name)}">'
        f"<figcaption>{_esc(p.name)}</figcaption></figure>"
        for p in pngs
    ]
    return "<h2>Figures</h2>" + "".join(parts)


def _videos(out_dir: Path, files: Any) -> str:
    """Every MP4 of ``out_dir``: embedded up to :data:`MAX_EMBEDDED_VIDEO_BYTES`, else linked."""
    videos = _files_in(out_dir, ".mp4", files)
    if not videos:
        return ""
    parts = []
    for p in videos:
        size = p.stat().st_size
        name = _esc(p.name)
        if size <= MAX_EMBEDDED_VIDEO_BYTES:
            parts.append(
                f'<figure class="video"><video controls preload="metadata">'
                f'<source type="video/mp4" src="{_data_uri(p, "video/mp4")}"></video>'
                f"<figcaption>{name}</figcaption></figure>"
            )
        else:
            href = _esc(urllib.parse.quote(p.name))
            limit = MAX_EMBEDDED_VIDEO_BYTES / 2**20
            parts.append(
                f'<p class="note video-link"><a href="{href}">{name}</a> ({size / 2**20:.1f} MB) is larger'
                f" than {limit:.0f} MB and was not embedded: the link opens it from the page's folder.</p>"
            )
    return "<h2>Video</h2>" + "".join(parts)


def _episode_cell(record: Mapping[str, Any], key: str, numeric: bool, digits: int) -> str:
    value = record.get(key)
    if numeric:
        number = _number(value)
        if number is None:
            return f'<td class="num missing" data-value="">{MISSING}</td>'
        shown = str(int(value)) if isinstance(value, int) else f"{number:.{digits}f}"
        return f'<td class="num" data-value="{number!r}">{shown}</td>'
    if value is None:
        return f'<td class="missing" data-value="">{MISSING}</td>'
    text = _fmt(value)
    return f'<td data-value="{text}">{text}</td>'


def _outcome_order(record: Mapping[str, Any]) -> tuple[bool, str]:
    outcome = record.get("outcome")
    return (outcome is None, "" if outcome is None else str(outcome))


def _episodes(records: Sequence[Mapping[str, Any]]) -> str:
    """The episode table, one row per record, by outcome (then in the records' order)."""
    head = "".join(
        f'<th scope="col" data-key="{key}" data-type="{"num" if numeric else "text"}"'
        + (' aria-sort="ascending"' if key == "outcome" else "")
        + f'><button type="button">{_esc(label)}</button></th>'
        for key, label, numeric, _ in EPISODE_COLUMNS
    )
    rows = []
    for i, record in enumerate(sorted(records, key=_outcome_order)):
        cells = "".join(_episode_cell(record, key, num, digits) for key, _, num, digits in EPISODE_COLUMNS)
        rows.append(f'<tr data-index="{i}">{cells}</tr>')
    return (
        f"<h2>Episodes ({len(records)})</h2>"
        "<p>Click a column header to sort by it; a second click turns the order round.</p>"
        f'<div class="scroll"><table id="episodes" data-sort="outcome:asc"><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(rows)}</tbody></table></div>"
    )


def _files(files: Any) -> str:
    if not isinstance(files, Mapping) or not files:
        return ""
    items = "".join(
        f'<li>{_esc(k)}: <a href="{_esc(urllib.parse.quote(str(v)))}">{_esc(v)}</a></li>'
        for k, v in files.items()
    )
    return f"<h2>Files</h2><ul>{items}</ul>"


def results_html(results: Mapping[str, Any], out_dir: Path) -> str:
    """The self-contained HTML page of an evaluation's results.

    Args:
        results: the content of ``results.json`` (:func:`eval.harness.evaluate`'s result); the
            keys it lacks are left out of the page.
        out_dir: the run's folder, whose PNG figures and MP4 videos the page embeds.

    Returns:
        The page, an HTML5 document that references nothing outside itself but the run's
        files (relative links).
    """
    out_dir = Path(out_dir)
    files = results.get("files")
    title, meta = _title(results)
    paper = results.get("paper_setting")
    reference = paper.get("reference") if isinstance(paper, Mapping) else None
    footer = "Generated from results.json by eval.html_report."
    if reference:
        footer += f" Paper: {_esc(reference)}."
    records = [r for r in results.get("records") or [] if isinstance(r, Mapping)]
    body = [
        f"<h1>{_esc(title)}</h1>",
        f'<p class="meta">{meta}</p>' if meta else "",
        "<h2>Summary</h2>",
        _summary(results),
        _outcomes(results),
        _estimation(results),
        _figures(out_dir, files),
        _videos(out_dir, files),
        _episodes(records),
        _files(files),
        f"<footer>{footer}</footer>",
    ]
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{_esc(title)}</title>\n<style>{_STYLE}</style>\n</head>\n<body>\n"
        + "\n".join(part for part in body if part)
        + f"\n<script>{_SCRIPT}</script>\n</body>\n</html>\n"
    )


def write_results_html(out_dir: Path, results: Mapping[str, Any]) -> str:
    """Write ``results.html`` (:func:`results_html`) into ``out_dir`` atomically.

    Returns:
        The file's name.
    """
    atomic_write_text(Path(out_dir) / RESULTS_HTML, results_html(results, Path(out_dir)))
    return RESULTS_HTML
