"""results.html (eval/html_report.py): the page's content, and the page in a real headless Chromium."""

from __future__ import annotations

import base64
import re
import shutil
import struct
import subprocess
import zlib
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest

from eval.html_report import MAX_EMBEDDED_VIDEO_BYTES, results_html, write_results_html
from eval.output import RESULTS_HTML, RESULTS_JSON, RESULTS_MD, write_results

EVIL = "<script>alert(1)</script>"


def _png(width: int = 96, height: int = 64) -> bytes:
    """A valid RGB PNG (a colour gradient), written by hand."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    rows = b"".join(
        b"\x00" + bytes(c for x in range(width) for c in (x * 255 // width, y * 255 // height, 128))
        for y in range(height)
    )
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(rows))
        + chunk(b"IEND", b"")
    )


def _record(seed: int, outcome: str, **kw: Any) -> dict[str, Any]:
    rec: dict[str, Any] = {
        "seed": seed,
        "suite": "paper",
        "policy": "expert",
        "scenario": {"door_yaw_deg": 3.0, "handle_side": "left", "opening": "push"},
        "outcome": outcome,
        "termination": outcome,
        "force_limit_by": None,
        "is_success": outcome == "success",
        "correct_outcome": outcome == "success",
        "final_phase": "walk_through",
        "stop_reason": None,
        "door_yaw_error_deg": 0.2,
        "door_normal_error_deg": 0.3,
        "handle_error_mm": 3.1,
        "peak_tool_force_n": 76.8,
        "sim_time_s": 9.5,
        "wall_time_s": 1.2,
        "steps": 475,
        "error": None,
    }
    rec.update(kw)
    return rec


def fake_results() -> dict[str, Any]:
    """A results.json with the keys _results_document writes, three records (seeds 9, 10, 100)."""
    records = [
        _record(
            9,
            "timeout",
            termination=None,
            final_phase="locate_handle",
            door_yaw_error_deg=0.5,
            handle_error_mm=None,
            peak_tool_force_n=40.2,
            sim_time_s=30.5,
        ),
        _record(10, "success"),
        _record(
            100,
            "force_limit",
            final_phase=EVIL,
            door_yaw_error_deg=None,
            handle_error_mm=None,
            peak_tool_force_n=130.0,
            sim_time_s=None,
        ),
    ]
    return {
        "episodes": 3,
        "env_id": "HexDoor-v0",
        "suite": "paper",
        "policy": "expert",
        "seed": 9,
        "seeds": [9, 11],
        "max_steps": 15000,
        "workers": 1,
        "env_kwargs": {},
        "policy_kwargs": {},
        "failure_definition": "an episode whose correct_outcome is false (crashes included)",
        "success_rate": 1 / 3,
        "successes": 1,
        "success_ci95": [0.0615, 0.7923],
        "correct_outcome_rate": 1 / 3,
        "correct_outcomes": 1,
        "correct_outcome_ci95": [0.0615, 0.7923],
        "outcomes": {"timeout": 1, "success": 1, "force_limit": 1},
        "failures": 2,
        "failures_by_phase": {"locate_handle": 1, EVIL: 1},
        "failures_by_termination": {"timeout": 1, "force_limit": 1},
        "force_limits_by": {"tool": 1},
        "crashes": 0,
        "door_yaw_error_deg": {"mean": 0.35, "median": 0.35, "max": 0.5, "n": 2},
        "door_normal_error_deg": {"mean": 0.3, "median": 0.3, "max": 0.3, "n": 3},
        "handle_error_mm": {"mean": 3.1, "median": 3.1, "max": 3.1, "n": 1},
        "peak_tool_force_n": {"median": 76.8, "max": 130.0, "n": 3},
        "peak_tool_force_by_phase_n": {"locate_door": {"median": 45.7, "max": 71.8, "n": 3}},
        "sim_time_s": {"median": 9.5, "mean": 13.3, "total": 40.0, "n": 3},
        "success_sim_time_s": {"median": 9.5, "mean": 9.5, "max": 9.5, "n": 1},
        "wall_time_s": {"median": 1.2, "mean": 1.2, "total": 3.6, "n": 3},
        "steps": {"median": 475.0, "total": 1425.0, "n": 3},
        "realtime_factor": 11.1,
        "total_wall_time_s": 3.7,
        "throughput_sim_s_per_wall_s": 10.8,
        "paper_setting": {"reference": "Chen, Gao & Pan (2017)", "results": "10 trials"},
        "suite_setting": {"door_height": {"fixed": 2.025}, "door_yaw_deg": {"uniform": [-45.0, 45.0]}},
        "platform": {"python": "3.11.7", "versions": {"mujoco": "3.3.0"}, "argv": ["hexdoor", "eval"]},
        "files": {"trace": "episode_9_trace.json", "episode_traces": "episode_traces.png"},
        "records": records,
    }


def _run_folder(tmp_path: Path, video_bytes: bytes | None = b"\x00\x00\x00\x18ftypmp42fake") -> Path:
    out = tmp_path / "run"
    out.mkdir()
    (out / "episode_traces.png").write_bytes(_png())
    (out / "success_map.png").write_bytes(_png(64, 48))  # any other PNG, e.g. a sweep's
    if video_bytes is not None:
        (out / "episode_9.mp4").write_bytes(video_bytes)
    return out


# ---------------------------------------------------------------------------
# The page's content
# ---------------------------------------------------------------------------
def test_page_embeds_the_folders_pngs_and_videos_and_references_nothing_outside(tmp_path: Path) -> None:
    out = _run_folder(tmp_path)
    page = results_html(fake_results(), out)
    assert page.startswith("<!DOCTYPE html>")
    png = base64.b64encode((out / "episode_traces.png").read_bytes()).decode()
    assert f'src="data:image/png;base64,{png}"' in page
    assert page.count('<figure class="figure">') == 2
    assert "<figcaption>episode_traces.png</figcaption>" in page
    assert "<figcaption>success_map.png</figcaption>" in page
    # the figure results.json names first, then the others by name
    assert page.index("episode_traces.png</figcaption>") < page.index("success_map.png</figcaption>")
    video = base64.b64encode((out / "episode_9.mp4").read_bytes()).decode()
    assert f'<source type="video/mp4" src="data:video/mp4;base64,{video}">' in page
    assert "<video controls" in page
    refs = re.findall(r"""(?:src|href)\s*=\s*["']?([^"'\s>]*)""", page)
    assert refs and not [r for r in refs if re.match(r"(?i)(https?:)?//", r)]
    assert "http://" not in page and "https://" not in page
    assert "<link" not in page and "<script src" not in page


def test_page_escapes_the_results_strings_and_has_one_row_per_record(tmp_path: Path) -> None:
    results = fake_results()
    page = results_html(results, _run_folder(tmp_path))
    assert EVIL not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert page.count('<tr data-index="') == len(results["records"])
    table = page[page.index('<table id="episodes"') :]
    # by outcome: force_limit, success, timeout
    seeds = re.findall(r'<tr data-index="\d+"><td class="num" data-value="[^"]*">(\d+)</td>', table)
    assert seeds == ["100", "10", "9"]
    assert "\u2013" in table  # the missing values
    assert '<td class="num missing" data-value="">\u2013</td>' in table
    title = "hexdoor evaluation: expert on the paper suite of HexDoor-v0"
    assert f"<title>{title}</title>" in page and "seeds 9\u201311" in page
    summary = page[page.index("<h2>Summary</h2>") : page.index("<h2>Figures</h2>")]
    for text in (
        "33.3 % (1/3), 95 % Wilson CI [6.2, 79.2] %",
        "median simulated time per episode",
        "9.50 s",
        "Failures by phase",
        "Failures by termination",
        "door yaw error (deg)",
        "peak tool force (N)",
        "130.00",
        "median wall time per episode",
    ):
        assert text in summary, text


def test_keys_an_older_run_lacks_are_left_out(tmp_path: Path) -> None:
    old = {
        "policy": "scripted",
        "suite": "paper",
        "episodes": 1,
        "seeds": [0, 0],
        "success_rate": 0.0,
        "successes": 0,
        "records": [{"seed": 0, "outcome": "timeout"}],
    }
    page = results_html(old, tmp_path)
    assert "0.0 % (0/1)" in page and "Wilson" not in page  # no interval recorded
    for absent in ("correct-outcome rate", "median wall time", "Estimation accuracy", "Outcomes", "<video"):
        assert absent not in page, absent
    assert page.count('<tr data-index="') == 1 and "No figures in this folder." in page


def test_a_video_over_20_mb_is_linked_not_embedded(tmp_path: Path) -> None:
    out = _run_folder(tmp_path, video_bytes=None)
    with (out / "episode_9.mp4").open("wb") as f:
        f.truncate(21 * 2**20)  # sparse: no 21 MB written
    assert (out / "episode_9.mp4").stat().st_size > MAX_EMBEDDED_VIDEO_BYTES
    page = results_html(fake_results(), out)
    assert "data:video/mp4" not in page and "<video" not in page
    assert '<a href="episode_9.mp4">episode_9.mp4</a> (21.0 MB)' in page and "not embedded" in page
    assert len(page) < 100_000


def test_write_results_writes_results_html_next_to_results_md(tmp_path: Path) -> None:
    out = _run_folder(tmp_path)
    results = fake_results()
    write_results(out, results)
    for name in (RESULTS_JSON, RESULTS_MD, RESULTS_HTML):
        assert (out / name).is_file(), name
    page = (out / RESULTS_HTML).read_text(encoding="utf-8")
    assert page == results_html(results, out) and "data:image/png;base64," in page
    assert write_results_html(out, results) == "results.html"
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # written atomically


def test_the_harness_names_results_html_among_the_files(tmp_path: Path) -> None:
    from eval.harness import _write_episode_files

    files = _write_episode_files(tmp_path, None, [], None, False)
    assert files["results_html"] == RESULTS_HTML == "results.html"
    assert files["results_md"] == RESULTS_MD


# ---------------------------------------------------------------------------
# The page in headless Chromium
# ---------------------------------------------------------------------------
class _Dom(HTMLParser):
    """What the tests read from a dumped DOM: <body>'s attributes, the table's seeds, the figures."""

    def __init__(self) -> None:
        super().__init__()
        self.body: dict[str, str | None] = {}
        self.figures = 0
        self.images: list[str] = []
        self.seeds: list[str] = []
        self.sorted_by: dict[str, str | None] = {}
        self._in_table = self._in_body_rows = False
        self._cell = -1
        self._text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "body":
            self.body = a
        elif tag == "figure" and "figure" in (a.get("class") or "").split():
            self.figures += 1
        elif tag == "img":
            self.images.append(a.get("src") or "")
        elif tag == "table" and a.get("id") == "episodes":
            self._in_table = True
        elif self._in_table and tag == "tbody":
            self._in_body_rows = True
        elif self._in_table and tag == "th" and a.get("aria-sort"):
            self.sorted_by[a.get("data-key") or ""] = a.get("aria-sort")
        elif self._in_body_rows and tag == "tr":
            self._cell = -1
        elif self._in_body_rows and tag == "td":
            self._cell += 1
            self._text = []

    def handle_data(self, data: str) -> None:
        self._text.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag == "table" and self._in_table:
            self._in_table = self._in_body_rows = False
        elif self._in_body_rows and tag == "td" and self._cell == 0:
            self.seeds.append("".join(self._text).strip())


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.fail(
        "Chromium not found, which the HTML report's browser test needs: run `make setup` "
        "(scripts/setup_env.sh installs the Debian package chromium)",
        pytrace=False,
    )


def _browse(url: str, profile: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    """Headless Chromium on ``url``; the JS console's messages are on its stderr."""
    cmd = [
        _chromium(),
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-extensions",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=5000",
        *extra,
        url,
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def _uncaught(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "CONSOLE" in line and "Uncaught" in line]


def _dom(url: str, profile: Path) -> tuple[_Dom, subprocess.CompletedProcess[str]]:
    proc = _browse(url, profile, "--dump-dom")
    dom = _Dom()
    dom.feed(proc.stdout)
    return dom, proc


def test_the_page_loads_in_chromium_without_errors_and_shows_table_and_figures(tmp_path: Path) -> None:
    out = _run_folder(tmp_path)
    write_results(out, fake_results())
    url = (out / RESULTS_HTML).as_uri()
    dom, proc = _dom(url, tmp_path / "profile")
    assert "data-js-error" not in dom.body, dom.body.get("data-js-error")
    assert not _uncaught(proc.stderr), _uncaught(proc.stderr)
    assert dom.body.get("data-ready") == "1", proc.stdout[-2000:]  # the page's script ran to its end
    assert dom.seeds == ["100", "10", "9"]  # one row per record, by outcome
    assert dom.sorted_by == {"outcome": "ascending"}
    assert dom.figures == 2 and all(src.startswith("data:image/png;base64,") for src in dom.images)
    assert len(dom.images) == 2

    shot = tmp_path / "results_html.png"
    _browse(url, tmp_path / "profile", f"--screenshot={shot}", "--window-size=1200,2000")
    print(f"screenshot of results.html: {shot}")
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_the_sort_given_in_the_address_applies_on_load(tmp_path: Path) -> None:
    out = _run_folder(tmp_path, video_bytes=None)
    write_results_html(out, fake_results())
    dom, proc = _dom((out / RESULTS_HTML).as_uri() + "#sort=sim_time_s:desc", tmp_path / "profile")
    assert dom.body.get("data-ready") == "1" and "data-js-error" not in dom.body
    assert not _uncaught(proc.stderr)
    assert dom.seeds == ["9", "10", "100"]  # 30.5 s, 9.5 s, then the missing one
    assert dom.sorted_by == {"sim_time_s": "descending"}


# Clicks the headers as a user would, after the page's own script set the table up, and writes
# the row order after each click into <body>.
_CLICKER = """
<script>
window.addEventListener("load", function () {
  var table = document.getElementById("episodes");
  function header(key) { return table.querySelector('th[data-key="' + key + '"]'); }
  function seeds() {
    return Array.prototype.map.call(table.tBodies[0].rows, function (r) {
      return r.cells[0].textContent; }).join(",");
  }
  var orders = [];
  ["sim_time_s", "seed", "seed", "outcome", "outcome"].forEach(function (key) {
    header(key).querySelector("button").click();
    orders.push(seeds());
  });
  var decoded = Array.prototype.filter.call(document.images, function (img) {
    return img.complete && img.naturalWidth > 0; }).length;
  document.body.setAttribute("data-orders", orders.join("|"));
  document.body.setAttribute("data-hash", window.location.hash);
  document.body.setAttribute("data-images-decoded", String(decoded));
});
</script>
"""


def test_clicking_a_header_sorts_and_a_second_click_turns_the_order_round(tmp_path: Path) -> None:
    out = _run_folder(tmp_path, video_bytes=None)
    page = results_html(fake_results(), out)
    clicker = out / "clicker.html"
    clicker.write_text(page.replace("</body>", _CLICKER + "</body>"), encoding="utf-8")
    dom, proc = _dom(clicker.as_uri(), tmp_path / "profile")
    assert dom.body.get("data-ready") == "1" and "data-js-error" not in dom.body
    assert not _uncaught(proc.stderr), _uncaught(proc.stderr)
    assert (dom.body.get("data-orders") or "").split("|") == [
        "10,9,100",  # sim_time_s ascending, as numbers (9.5 < 30.5), the missing one last
        "9,10,100",  # seed ascending, as numbers
        "100,10,9",  # seed again: descending
        "100,10,9",  # outcome ascending, as text: force_limit, success, timeout
        "9,10,100",  # outcome again: descending
    ]
    assert dom.sorted_by == {"outcome": "descending"}
    assert dom.body.get("data-hash") == "#sort=outcome:desc"
    assert dom.body.get("data-images-decoded") == "2"  # the embedded PNGs decode


def test_a_script_error_would_be_seen(tmp_path: Path) -> None:
    """The console check is not vacuous: Chromium reports an uncaught error on its stderr."""
    page = tmp_path / "broken.html"
    page.write_text("<!DOCTYPE html><html><body><script>null.x = 1;</script></body></html>", encoding="utf-8")
    _, proc = _dom(page.as_uri(), tmp_path / "profile")
    assert _uncaught(proc.stderr), proc.stderr[-3000:]
