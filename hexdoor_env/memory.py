"""Giving freed memory back to the operating system after models are dropped.

Every new door compiles a new ``MjModel`` and allocates a new ``MjData``; the env keeps a few
models and drops them all when it has seen more.  glibc keeps the freed blocks in its heap, where
later, differently sized allocations fragment it, so a process that resets onto thousands of
doors grows (``bench/bench_memory.py``).  ``malloc_trim`` returns the free parts of the heap.
Elsewhere (another C library, another OS) this is a no-op.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
from collections.abc import Callable

__all__ = ["release_freed_memory"]


@functools.cache
def _malloc_trim() -> Callable[[int], int] | None:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        libc = ctypes.CDLL(name)
        trim = libc.malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return trim


def release_freed_memory() -> bool:
    """Ask the C library to return freed heap memory to the OS; True where it could be asked."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
