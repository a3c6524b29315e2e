"""The optional C kernels of the 1 kHz control layer, and the switch between them and numpy.

``hexdoor_env/_fastpath.c`` transcribes five pieces of the control layer operation for
operation: :meth:`~hexdoor_env.body_control.MassDamper.rollout` (Eq. 7),
:func:`~hexdoor_env.kinematics.inverse_kinematics_batch` (Eqs 2-3),
:meth:`~hexdoor_env.kinematics.StanceEstimator.estimate` (Eq. 5) and, in
:class:`~hexdoor_env.gait.TripodGait`, the feet's offsets from nominal and the per-tick foot
targets of :meth:`~hexdoor_env.gait.TripodGait.plan`.  Their results are
bit-identical to the numpy and Python-float code, which stays the reference and runs whenever
the kernels are absent, switched off, or hand a case back (non-finite input, a leg whose warm
start fails, a one-tick rollout).  The kernels only remove numpy's per-call overhead, which is
most of the cost on the 20-tick arrays of one env step.

The extension is built by ``pip install`` when a C compiler is available (``setup.py`` marks it
optional, so an install without one still works, on numpy).  Set ``HEXDOOR_FASTPATH=0`` before
importing ``hexdoor_env`` to run the reference; :func:`backend` says which one runs.
"""

from __future__ import annotations

import os
from types import ModuleType

#: Values of ``HEXDOOR_FASTPATH`` that switch the kernels off.
_OFF = ("0", "false", "no", "off")


#: How reports name each :func:`backend`.
BACKEND_LABELS = {"c": "C kernels", "numpy": "numpy reference"}


def switched_off() -> bool:
    """Whether ``HEXDOOR_FASTPATH`` asks for the numpy reference."""
    return os.environ.get("HEXDOOR_FASTPATH", "1").strip().lower() in _OFF


def _load() -> ModuleType | None:
    if switched_off():
        return None
    try:
        from hexdoor_env import _fastpath  # type: ignore[attr-defined]
    except ImportError:
        return None
    return _fastpath


#: The C module, or None when the numpy reference runs.  Looked up at every call, so a test may
#: set it to None to run the reference in the same process.
kernels: ModuleType | None = _load()


def backend() -> str:
    """``"c"`` when the C kernels run, ``"numpy"`` when the reference does."""
    return "c" if kernels is not None else "numpy"
