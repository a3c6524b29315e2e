"""The optional C kernels of the 1 kHz control layer, and the switch between them and the reference.

Each formula of the per-step path has one reference and at most one fast path beside it.
``hexdoor_env/_fastpath.c`` is the fast path of five, each transcribed operation for operation from
its reference:

* ``rollout``: the numpy closed form of :meth:`~hexdoor_env.body_control.MassDamper.rollout`
  (Eq. 7, with the rotations of :func:`~hexdoor_env.body_control.rotation_vectors_to_matrices`);
* ``ik_batch``: the numpy of :func:`~hexdoor_env.kinematics.inverse_kinematics_batch` (Eqs 2-3);
* ``foot_offsets``: the numpy of :meth:`~hexdoor_env.gait.TripodGait.offset_list` and of the
  trigger's prediction (with :func:`~hexdoor_env.body_control.rotation_vector_rows` for the turn);
* ``gait_ticks``: the numpy per-tick foot targets of :meth:`~hexdoor_env.gait.TripodGait.plan`;
* ``stance_estimate``: the warm path of :meth:`~hexdoor_env.kinematics.StanceEstimator.estimate`
  (Eq. 5), whose reference is in Python floats (its Newton solves agree with the numpy quartic
  and SVD of :func:`~hexdoor_env.kinematics.body_pose_from_stance` only to rounding).  Eq. 5 so
  has a cold solve (no fast path) and a warm solve with its kernel; the docstring of
  :mod:`hexdoor_env.kinematics.stance_estimator` says why the Python warm solve stays, and which
  places and tests a change to the formula involves.

Their results are bit-identical to the reference, which runs whenever the kernels are absent,
switched off, or hand a case back (non-finite input, a leg whose warm start fails, a rotation fit
that does not converge, a one-tick rollout).  The kernels only remove numpy's per-call overhead,
which is most of the cost on the 20-tick arrays of one env step.  The F/T sensor's per-step
formulas have no kernel; their fast path is in Python floats instead, beside their numpy reference
(:mod:`hexdoor_env.ft_sensor`).  ``tests/test_fastpath.py`` and ``tests/test_speed_paths.py``
compare each fast path with its reference.  Two formulas exist in two roundings, because episodes
have always used both: Rodrigues' rotation of one vector and of a batch (see
:func:`~hexdoor_env.body_control.rotation_vector_rows`), and the gait's predicted body pose for its
landing targets and for its step trigger.

The extension is built by ``pip install`` when a C compiler is available (``setup.py`` marks it
optional, so an install without one still works, on numpy).  Set ``HEXDOOR_FASTPATH=0`` before
importing ``hexdoor_env`` to run the reference; :func:`backend` says which one runs.  The packed
arrays some kernels take have one layout table, :mod:`hexdoor_env.fastpath_layouts`, from which
the C header is generated; a module built from another table is not used (the reference runs,
with a warning).
"""

from __future__ import annotations

import os
import warnings
from types import ModuleType

from hexdoor_env import fastpath_layouts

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
    # The packed arrays' offsets are compiled in (hexdoor_env/_fastpath_layouts.h): a module built
    # from another layout table would read misplaced values, so the reference runs instead.
    built = getattr(_fastpath, "LAYOUTS_DIGEST", None)
    if built != fastpath_layouts.DIGEST:
        warnings.warn(
            f"hexdoor_env._fastpath was built from another layout table ({built}, this code has "
            f"{fastpath_layouts.DIGEST}): running the numpy reference; rebuild it with `pip install -e .`",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    return _fastpath


#: The C module, or None when the numpy reference runs.  Looked up at every call, so a test may
#: set it to None to run the reference in the same process.
kernels: ModuleType | None = _load()


def backend() -> str:
    """``"c"`` when the C kernels run, ``"numpy"`` when the reference does."""
    return "c" if kernels is not None else "numpy"
