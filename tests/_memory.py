"""Giving memory back (no JAX import here: conftest.py uses it in the xdist controller)."""

import ctypes
import ctypes.util
import sys


def malloc_trim():
    """Give freed memory back to the OS (glibc keeps it otherwise, and RSS only grows)."""
    name = ctypes.util.find_library("c")
    if name and sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(name).malloc_trim(0)
        except (OSError, AttributeError):
            pass


def free_compiled_programs():
    """Drop every compiled program of this process (JAX's caches, eager primitives
    included) and give the memory back."""
    jax = sys.modules.get("jax")
    if jax is not None:
        jax.clear_caches()
    malloc_trim()
