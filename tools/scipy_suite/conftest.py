"""Put jaxrot's objects where SciPy's test files import SciPy's.

`tools/scipy_suite/run.py` copies SciPy's own test files and this file into a scratch
folder and runs them there. Before the test modules are imported, this conftest replaces
`Rotation`, `Slerp`, `RotationSpline` and `RigidTransform` in `scipy.spatial.transform`
by thin adapters around jaxrot's classes of the same names. The adapters change no value:
they pass arguments through (unwrapping adapters into jaxrot objects) and convert jaxrot's
JAX arrays to NumPy arrays on the way out (0-d results to NumPy scalars), because SciPy's
assertions (`xp_assert_close` and friends) check that the actual and the expected array
come from the same namespace and are both arrays or both scalars.

A class that jaxrot does not have yet (every class, in the runner's control run) is
replaced by a placeholder that raises `NotImplementedError` on any use, so that its tests
fail (and are counted) instead of silently testing SciPy's own class.
"""

from __future__ import annotations

import copy
import os

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import scipy._lib._array_api as _array_api  # noqa: E402
import scipy.spatial.transform as _transform  # noqa: E402

import jaxrot  # noqa: E402

NAMES = ("Rotation", "Slerp", "RotationSpline", "RigidTransform")
# The control run: every class a placeholder. An item that passes then does not use them
# (it tests SciPy's internals), and the runner leaves it out of the count.
CONTROL = os.environ.get("JAXROT_SCIPY_SUITE_CONTROL") == "1"


def _native_types():
    return tuple(getattr(jaxrot, n) for n in NAMES if hasattr(jaxrot, n))


def _unwrap(x):
    """Adapters (also inside lists and tuples) to the jaxrot objects they hold."""
    if isinstance(x, _Adapter):
        return x._obj
    if isinstance(x, list):
        return [_unwrap(v) for v in x]
    if isinstance(x, tuple):
        return tuple(_unwrap(v) for v in x)
    return x


def _wrap(x):
    """jaxrot objects to adapters, JAX arrays to NumPy arrays (also inside tuples)."""
    if isinstance(x, jax.Array):
        # A fresh, writable NumPy array, and a NumPy scalar for a 0-d result (NumPy's
        # convention for reductions, which SciPy's assertions check; JAX has only arrays).
        x = np.array(x)
        return x[()] if x.ndim == 0 else x
    if isinstance(x, tuple):
        return tuple(_wrap(v) for v in x)
    if isinstance(x, list):
        return [_wrap(v) for v in x]
    for name in NAMES:
        native = getattr(jaxrot, name, None)
        if native is not None and isinstance(x, native):
            return ADAPTERS[name]._from_native(x)
    return x


def _call(fn, *args, **kwargs):
    args = tuple(_unwrap(a) for a in args)
    kwargs = {k: _unwrap(v) for k, v in kwargs.items()}
    return _wrap(fn(*args, **kwargs))


class _AdapterMeta(type):
    """Class attributes (the `from_*` constructors, `identity`, `random`, ...) come from
    the jaxrot class, called through `_call`."""

    def __getattr__(cls, name):
        if name.startswith("__"):
            raise AttributeError(name)
        native = getattr(jaxrot, cls._name, None)
        attr = getattr(native, name, None)
        if CONTROL or attr is None or callable(attr):
            # resolved when called: a test file may name a method at import time
            def method(*args, **kwargs):
                return _call(getattr(cls._native(), name), *args, **kwargs)

            method.__name__ = name
            return method
        return _wrap(attr)


class _Adapter(metaclass=_AdapterMeta):
    _name = ""

    @classmethod
    def _native(cls):
        native = None if CONTROL else getattr(jaxrot, cls._name, None)
        if native is None:
            raise NotImplementedError(f"jaxrot has no {cls._name} yet")
        return native

    @classmethod
    def _from_native(cls, obj):
        self = object.__new__(cls)
        object.__setattr__(self, "_obj", obj)
        return self

    def __init__(self, *args, **kwargs):
        obj = _unwrap(self._native()(*_unwrap(args), **{k: _unwrap(v) for k, v in kwargs.items()}))
        object.__setattr__(self, "_obj", obj)

    def __getattr__(self, name):
        if name == "_obj":
            raise AttributeError(name)
        attr = getattr(self._obj, name)
        if callable(attr):

            def method(*args, **kwargs):
                return _call(attr, *args, **kwargs)

            method.__name__ = name
            return method
        return _wrap(attr)

    # Python looks special methods up on the type, not through __getattr__.
    def __call__(self, *args, **kwargs):
        return _call(self._obj, *args, **kwargs)

    def __mul__(self, other):
        return _call(type(self._obj).__mul__, self._obj, other)

    def __pow__(self, n, modulo=None):
        if modulo is not None:
            return _call(type(self._obj).__pow__, self._obj, n, modulo)
        return _call(type(self._obj).__pow__, self._obj, n)

    def __getitem__(self, idx):
        return _call(type(self._obj).__getitem__, self._obj, idx)

    def __setitem__(self, idx, value):
        obj = self._obj
        obj[idx] = _unwrap(value)  # jaxrot rebinds the array it holds
        object.__setattr__(self, "_obj", obj)

    def __len__(self):
        return len(self._obj)

    def __iter__(self):
        return (_wrap(x) for x in iter(self._obj))

    def __bool__(self):
        return bool(self._obj) if hasattr(type(self._obj), "__bool__") else True

    def __repr__(self):
        return repr(self._obj)

    def __copy__(self):
        return type(self)._from_native(copy.copy(self._obj))

    def __deepcopy__(self, memo):
        return type(self)._from_native(copy.deepcopy(self._obj, memo))

    def __reduce__(self):
        return (type(self)._from_native, (self._obj,))


# SciPy's tests mark each test with the array backends its functions support, looked up
# by SciPy's function objects; on the NumPy backend alone the marks do nothing.
_array_api.make_xp_pytest_marks = lambda *funcs, **kwargs: []
_array_api.make_xp_test_case = lambda *funcs, **kwargs: lambda test: test

ADAPTERS = {name: type(name, (_Adapter,), {"_name": name}) for name in NAMES}
for _name, _adapter in ADAPTERS.items():
    _adapter.__module__ = __name__
    globals()[_name] = _adapter  # importable by name, so that pickling works
    setattr(_transform, _name, _adapter)
