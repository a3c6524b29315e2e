"""File output of an evaluation: JSON-safe values, atomic writes, the video and the results files.

Every file is written atomically (a temp file in the same directory, then ``os.replace``), so
an interrupted run leaves either the old file or the new one, never half of one:

* :func:`write_results`: ``results.json``, its readable Markdown tables ``results.md``
  (:mod:`eval.report`) and its self-contained HTML page ``results.html`` (:mod:`eval.html_report`:
  the summary, the folder's figures and videos embedded, a sortable table of the episodes);
* :func:`write_trace`: ``episode_<seed>_trace.json``, the recorded episode's per-step trace;
* :func:`append_json_line`: one line of ``episodes.jsonl``, flushed as each episode finishes;
* :class:`VideoWriter`: ``episode_<seed>.mp4``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import NDArray

from eval.report import results_markdown

#: Names of the results files in the output folder.
RESULTS_JSON = "results.json"
RESULTS_MD = "results.md"
RESULTS_HTML = "results.html"
EPISODES_JSONL = "episodes.jsonl"


def _file_mode() -> int:
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


_FILE_MODE = _file_mode()


def to_jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays as python numbers/lists and non-finite floats as ``None``."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if math.isfinite(f) else None
    if value is None or isinstance(value, str):
        return value
    return repr(value)


def _temp_sibling(target: Path) -> Path:
    """A new empty temp file next to ``target`` that keeps its extension (ffmpeg reads the format from it)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=f".tmp{target.suffix}")
    os.close(fd)
    os.chmod(name, _FILE_MODE)  # mkstemp makes it 0600; results are ordinary files
    return Path(name)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temp path in ``path``'s directory; on success it replaces ``path`` atomically.

    On an exception the temp file is removed and ``path`` is untouched.
    """
    target = Path(path)
    tmp = _temp_sibling(target)
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (temp file in the same directory, then ``os.replace``)."""
    with atomic_path(path) as tmp:
        with tmp.open("w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` (made JSON-safe by :func:`to_jsonable`) as strict, indented JSON, atomically."""
    atomic_write_text(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def append_json_line(log: TextIO, obj: Any) -> None:
    """Append ``obj`` as one line of strict JSON to an open JSON-lines file and flush it."""
    log.write(json.dumps(obj, allow_nan=False) + "\n")
    log.flush()


def trace_file_name(seed: int) -> str:
    """The name of a recorded episode's trace file."""
    return f"episode_{seed}_trace.json"


def write_trace(out: Path, record: Mapping[str, Any]) -> str:
    """Write a recorded episode's ``{seed, trace}`` into ``out``; return the file's name."""
    name = trace_file_name(record["seed"])
    atomic_write_json(out / name, {"seed": record["seed"], "trace": record["trace"]})
    return name


def write_results(out: Path, results: Mapping[str, Any]) -> None:
    """Write ``results.json``, ``results.md`` (its Markdown tables) and ``results.html`` into ``out``.

    ``results.html`` embeds the PNG figures and MP4 videos already in ``out``: write them first.
    """
    from eval.html_report import write_results_html  # it imports this module

    atomic_write_json(out / RESULTS_JSON, results)
    atomic_write_text(out / RESULTS_MD, results_markdown(results))
    write_results_html(out, results)


class VideoWriter:
    """MP4 frames from the env's ``rgb_array`` renderer, written to a temp file then moved in place."""

    def __init__(self, path: str | os.PathLike[str], fps: float) -> None:
        import imageio.v2 as imageio

        self.path = Path(path)
        self._tmp = _temp_sibling(self.path)
        try:
            self._writer = imageio.get_writer(
                str(self._tmp), format="FFMPEG", fps=fps, codec="libx264", quality=7, macro_block_size=8
            )
        except Exception:
            self._tmp.unlink(missing_ok=True)
            raise
        self.frames = 0

    def add(self, frame: NDArray[Any] | None) -> None:
        """Append one RGB frame (``None``, e.g. from a renderer without a frame, is skipped)."""
        if frame is not None:
            self._writer.append_data(np.asarray(frame))
            self.frames += 1

    def close(self) -> None:
        """Finish the file and move it into place (removed instead if it has no frame)."""
        try:
            self._writer.close()
            if self.frames:
                os.replace(self._tmp, self.path)
        finally:
            self._tmp.unlink(missing_ok=True)
