"""A pytest plugin that checks jaxrot's annotations at run time (jaxtyping + beartype).

`-p tests._annotation_hook` (the suite's addopts) installs an import hook before anything
imports jaxrot. Each jaxrot module runs as written; then every function defined at its
top level or in one of its classes that carries annotations is replaced, in the module
and the class, by `jaxtyping.jaxtyped(typechecker=beartype.beartype)` of it, and every
dataclass (equinox Modules included) checks its fields on construction. Calls between
jaxrot modules go through the module globals, so internal calls are checked too.

This is the check of `--jaxtyping-packages=jaxrot,beartype.beartype` (jaxtyping's own
hook) without its cost: that hook rewrites the source and wraps every function, nested
closures and unannotated helpers included, which made the suite spend 6 % (gradients) to
33 % (command line) of its CPU in wrappers that check nothing (measured 2026-12-20).
Nested functions and unannotated ones are not checked here.
"""

import importlib.abc
import importlib.machinery
import inspect
import sys

PACKAGE = "jaxrot"


def _annotated(fn) -> bool:
    return bool(getattr(fn, "__annotations__", None))


def _checked(fn):
    import beartype
    import jaxtyping

    return jaxtyping.jaxtyped(fn, typechecker=beartype.beartype)


def _instrument_class(cls):
    import dataclasses

    # A dataclass's __init__ is wrapped by jaxtyped(cls) below, any other one here.
    skip = {"__init__"} if dataclasses.is_dataclass(cls) else set()
    for name, attr in list(vars(cls).items()):
        if inspect.isfunction(attr):
            target = attr
        elif isinstance(attr, (classmethod, staticmethod)):
            target = attr.__func__
        elif isinstance(attr, property):
            target = attr.fget
        else:
            # equinox wraps a Module's methods in descriptors of its own: check the
            # function inside, and keep the descriptor.
            inner = getattr(attr, "method", None)
            if inspect.isfunction(inner) and _annotated(inner) and name not in skip:
                attr.method = _checked(inner)
            continue
        if target is None or not _annotated(target) or name in skip:
            continue
        setattr(cls, name, _checked(attr))
    if dataclasses.is_dataclass(cls):
        _checked(cls)  # wraps __init__: the fields are checked on construction


def _instrument(module):
    for name, obj in list(vars(module).items()):
        if getattr(obj, "__module__", None) != module.__name__:
            continue
        if inspect.isfunction(obj) and _annotated(obj):
            setattr(module, name, _checked(obj))
        elif inspect.isclass(obj):
            _instrument_class(obj)


class _Loader(importlib.abc.Loader):
    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        self._loader.exec_module(module)
        _instrument(module)

    def __getattr__(self, name):
        return getattr(self._loader, name)


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path, target=None):
        if fullname != PACKAGE and not fullname.startswith(PACKAGE + "."):
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None:
            return spec
        spec.loader = _Loader(spec.loader)
        return spec


def install():
    if any(name == PACKAGE or name.startswith(PACKAGE + ".") for name in sys.modules):
        raise RuntimeError("jaxrot is imported already: its annotations cannot be checked")
    sys.meta_path.insert(0, _Finder())


def pytest_load_initial_conftests(early_config, parser, args):
    install()
