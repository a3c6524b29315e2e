"""The packed float64 layouts that the C kernels and their Python packers share: one table.

The kernels of ``hexdoor_env/_fastpath.c`` read some of their inputs as one flat float64 array
with fixed offsets (the per-geometry leg data, the constants of the warm solve, the ground fit) or
as rows of one layout each (the stance legs' frames), and the Python code of
:mod:`hexdoor_env.kinematics` writes those arrays.  Both sides must agree on every offset; a
value read from the wrong slot gives wrong poses without any error.  So each layout is written
once, here, as an ordered tuple of (C name, size) fields:

* the C side reads ``hexdoor_env/_fastpath_layouts.h``, generated from this table by
  ``python scripts/generate_fastpath_layouts.py --write`` (the header is committed, so a build
  needs no Python step; ``--check`` compares it with the table);
* the Python side packs with :meth:`Layout.pack`, which takes the values by field name, checks
  their sizes and writes them in the table's order;
* ``tests/test_fastpath.py`` fails when the committed header is not what the table generates,
  or when a packed array's length is not its layout's;
* the header also carries :data:`DIGEST`, a hash of the table, which the built module exposes as
  ``LAYOUTS_DIGEST``: :mod:`hexdoor_env.fastpath` runs the numpy reference (with a warning) where
  a module built from another table is found, rather than let it read misplaced values.

The enum names are the ones the kernels have always used; a field's constant is its offset, and
``size_name`` (where a layout has one) the total length (of one row, for a row layout).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

#: Legs of the robot (``geometry.NUM_LEGS``; the kernels' ``NUM_LEGS``).  Not imported from
#: :mod:`hexdoor_env.geometry`, to keep this module's imports light; the tests check they agree.
LEGS = 6

#: What :meth:`Layout.pack` takes for a field: a float, a sequence of floats or an array.
PackValue = float | Sequence[float] | NDArray[Any]

#: The generated header, next to the C source that includes it.
HEADER = Path(__file__).with_name("_fastpath_layouts.h")


class Field(NamedTuple):
    """One slot of a layout: the C enum constant naming its offset, and its number of float64s."""

    name: str
    size: int
    #: True for the tail of a layout whose length depends on the stance: ``size`` values per foot.
    per_foot: bool = False


class Layout(NamedTuple):
    """An ordered packed float64 array read by ``_fastpath.c`` and written by Python."""

    title: str  # what the array is, and who packs it (the header's comment)
    fields: tuple[Field, ...]
    size_name: str | None = None  # enum constant of the total length, where the C uses one

    def offset(self, name: str) -> int:
        """The offset of field ``name`` (its enum value)."""
        offset = 0
        for field in self.fields:
            if field.name == name:
                return offset
            if field.per_foot:
                break
            offset += field.size
        raise KeyError(f"{name} is not a field of {self.title!r}, or follows its per-foot tail")

    def length(self, feet: int | None = None) -> int:
        """The array's length; a layout with a per-foot tail needs the number of ``feet``."""
        total = 0
        for field in self.fields:
            if field.per_foot:
                if feet is None:
                    raise ValueError(f"{self.title!r} has a per-foot tail: give the number of feet")
                total += field.size * feet
            else:
                total += field.size
        return total

    def pack(self, values: Mapping[str, PackValue], feet: int | None = None) -> NDArray[np.float64]:
        """The array: ``values`` by field name (floats, sequences or arrays), in the table's order.

        Every field must be given, with its size (``size * feet`` for a per-foot tail); the
        values are copied unchanged (a float64 array of the same floats).
        """
        names = [field.name for field in self.fields]
        if feet is None and any(field.per_foot for field in self.fields):
            raise ValueError(f"{self.title!r} has a per-foot tail: give the number of feet")
        if set(values) != set(names):
            missing = sorted(set(names) - set(values))
            extra = sorted(set(values) - set(names))
            raise ValueError(f"{self.title!r}: missing {missing}, unknown {extra}")
        flat: list[float] = []
        for field in self.fields:
            value = values[field.name]
            if isinstance(value, np.ndarray):
                items = value.ravel().tolist()
            elif isinstance(value, int | float | np.generic):
                items = [value]
            else:
                items = list(value)
            want = field.size * feet if field.per_foot and feet is not None else field.size
            if len(items) != want:
                raise ValueError(f"{self.title!r}: {field.name} needs {want} values, got {len(items)}")
            flat += items
        return np.array(flat, dtype=np.float64)


#: ``_LegData.packed`` (hexdoor_env/kinematics/leg_data.py), read by ``ik_batch``.
LEG_DATA = Layout(
    "the packed leg data (kinematics/leg_data.py, _LegData.packed)",
    (
        Field("LD_ROT", LEGS * 9),  # (6, 3, 3) LCS axes (columns) in the RCS
        Field("LD_TRANS", LEGS * 3),  # (6, 3) LCS origins
        Field("LD_LO", LEGS * 3),  # (6, 3) stroke minima
        Field("LD_HI", LEGS * 3),  # (6, 3) stroke maxima
        Field("LD_S", 1),
        Field("LD_H_U", 1),
        Field("LD_H_S", 1),
        Field("LD_DD", 1),
        Field("LD_MINUS_2DU", 1),
        Field("LD_CONST", 1),
        Field("LD_COS_LIMIT", 1),
        Field("LD_SIN_LIMIT", 1),
        Field("LD_TINY", 1),
    ),
    size_name="LD_SIZE",
)

#: ``StanceEstimator._packed`` (hexdoor_env/kinematics/stance_estimator.py), read by ``stance_estimate``.
WARM_CONSTANTS = Layout(
    "the packed warm-solve constants (kinematics/stance_estimator.py, StanceEstimator._packed)",
    tuple(
        Field(name, 1)
        for name in (
            "WC_S",
            "WC_H_S",
            "WC_H_S2",
            "WC_HALF_CONST",
            "WC_A_PER_RHO",
            "WC_INV_DD",
            "WC_QUARTER_INV_DU",
            "WC_C_MIN",
            "WC_RESIDUAL_TOL",
            "WC_MAX_STEPS",
            "WC_MIN_STEPS",
            "WC_STEP_TOL",
            "WC_ROT_MAX_STEPS",
            "WC_ROT_STEP_TOL",
            "WC_POLAR_MIN_DET",
        )
    ),
    size_name="WC_SIZE",
)

#: One row of ``_Stance.packed_frames`` (hexdoor_env/kinematics/stance_estimator.py), read by
#: ``stance_estimate``: a stance leg's LCS frame in the RCS.  The array holds one such row per stance
#: leg, in the stance's order, (n, SF_SIZE); the kernel reads row j at ``SF_SIZE * j``.
STANCE_FRAME = Layout(
    "one stance leg's row of the packed LCS frames (kinematics/stance_estimator.py, _Stance.packed_frames)",
    (
        Field("SF_AXES", 9),  # the LCS axes in the RCS, row-major 3x3 (the leg's block of LD_ROT)
        Field("SF_ORIGIN", 3),  # the LCS origin in the RCS (the leg's row of LD_TRANS)
    ),
    size_name="SF_SIZE",
)

#: ``_GroundFit.packed`` for three feet (hexdoor_env/kinematics/stance.py): the trilateration frame
#: and the feet.
GROUND_FIT_THREE = Layout(
    "a packed ground fit of three feet (kinematics/stance.py, _GroundFit.packed)",
    (
        Field("GF_N", 1),  # the number of feet, 3
        Field("GF_P1", 3),
        Field("GF_EX", 3),
        Field("GF_EY", 3),
        Field("GF_EZ", 3),
        Field("GF_D", 1),
        Field("GF_I", 1),
        Field("GF_J", 1),
        Field("GF_SIGN", 1),
        Field("GF_GROUND", 9),  # the three feet in the GCS, a row each
    ),
)

#: ``_GroundFit.packed`` for more than three feet: the feet's centroid and the centred feet.
GROUND_FIT_MANY = Layout(
    "a packed ground fit of n > 3 feet (kinematics/stance.py, _GroundFit.packed)",
    (
        Field("GF_N", 1),  # the number of feet, n
        Field("GF_CENTROID", 3),
        Field("GF_CENTRED", 3, per_foot=True),  # (n, 3)
    ),
)

#: Every layout, in the header's order.
LAYOUTS: tuple[Layout, ...] = (LEG_DATA, WARM_CONSTANTS, STANCE_FRAME, GROUND_FIT_THREE, GROUND_FIT_MANY)


def _validate(layout: Layout) -> None:
    """A table the generator can write: unique names, positive sizes, a per-foot tail only last."""
    names = [field.name for field in layout.fields]
    if len(set(names)) != len(names) or layout.size_name in names:
        raise ValueError(f"{layout.title!r}: a name appears twice")
    if any(field.size < 1 for field in layout.fields):
        raise ValueError(f"{layout.title!r}: every field needs a size >= 1")
    if any(field.per_foot for field in layout.fields[:-1]):
        raise ValueError(f"{layout.title!r}: only the last field can be per foot")


for _layout in LAYOUTS:
    _validate(_layout)

#: A hash of the table: the header defines it, the built module exposes it (``LAYOUTS_DIGEST``).
DIGEST = hashlib.sha256(
    repr([(layout.size_name, [tuple(field) for field in layout.fields]) for layout in LAYOUTS]).encode()
).hexdigest()[:16]


def _constants(layout: Layout) -> list[tuple[str, int, str]]:
    """(name, value, comment) of the enum constants of ``layout``."""
    out: list[tuple[str, int, str]] = []
    offset = 0
    for field in layout.fields:
        if field.per_foot:
            out.append((field.name, offset, f"{field.size} values per foot"))
            break
        out.append((field.name, offset, f"{field.size} values" if field.size > 1 else ""))
        offset += field.size
    if layout.size_name is not None:
        out.append((layout.size_name, offset, "the length"))
    return out


def header_text() -> str:
    """The C header for :data:`LAYOUTS` (what ``--write`` writes and the tests compare)."""
    lines = [
        "/*",
        " * Generated by `python scripts/generate_fastpath_layouts.py --write` from the table in",
        " * hexdoor_env/fastpath_layouts.py: do not edit; edit the table and regenerate.",
        " *",
        " * The offsets of the packed float64 arrays that hexdoor_env/_fastpath.c reads and the Python",
        " * code of hexdoor_env/kinematics/ writes (Layout.pack); tests/test_fastpath.py checks that",
        " * this file is what the table generates.",
        " */",
        "#ifndef HEXDOOR_FASTPATH_LAYOUTS_H",
        "#define HEXDOOR_FASTPATH_LAYOUTS_H",
        "",
        "/* A hash of the table; the module exposes it as LAYOUTS_DIGEST (hexdoor_env/fastpath.py). */",
        f'#define FASTPATH_LAYOUTS_DIGEST "{DIGEST}"',
    ]
    seen: dict[str, int] = {}
    for layout in LAYOUTS:
        entries = []
        for name, value, comment in _constants(layout):
            if name in seen:  # a field two layouts share (GF_N): declared once
                if seen[name] != value:
                    raise ValueError(f"{name} is {seen[name]} in one layout and {value} in another")
                continue
            seen[name] = value
            entries.append((name, value, comment))
        lines += ["", f"/* Layout of {layout.title}. */", "enum {"]
        width = max(len(f"{name} = {value},") for name, value, _ in entries)
        for i, (name, value, comment) in enumerate(entries):
            text = f"{name} = {value}" + ("," if i + 1 < len(entries) else "")
            lines.append(f"    {text:<{width}} /* {comment} */" if comment else f"    {text}")
        lines.append("};")
    lines += ["", "#endif /* HEXDOOR_FASTPATH_LAYOUTS_H */", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``--write`` the header, or ``--check`` that the committed one is up to date (exit 1 if not)."""
    parser = argparse.ArgumentParser(
        prog="python scripts/generate_fastpath_layouts.py",
        description=f"Generate {HEADER.name} from the layout table.",
    )
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", action="store_true", help=f"write {HEADER}")
    group.add_argument("--check", action="store_true", help=f"exit 1 if {HEADER} is out of date")
    args = parser.parse_args(argv)
    text = header_text()
    if args.write:
        HEADER.write_text(text)
        print(f"wrote {HEADER}")
        return 0
    if not HEADER.exists() or HEADER.read_text() != text:
        print(f"{HEADER} is out of date: run {parser.prog} --write", file=sys.stderr)
        return 1
    return 0
