"""The registry of the public API (`tests/registry.py`) is complete and right: one entry
per callable in `jaxrot.__all__` (the classes excepted), argument names as in the
signatures, example arguments of the stated shapes, outputs of the stated shapes and
kinds."""

import inspect

import jax
import numpy as np
import pytest

import jaxrot

from . import registry


def test_registry_covers_every_public_function():
    public = {name: getattr(jaxrot, name) for name in jaxrot.__all__}
    classes = {name for name, obj in public.items() if isinstance(obj, type)}
    functions = {name for name, obj in public.items() if callable(obj)} - classes
    # The classes: results (FitResult, EulerIdentification, ConventionMatch, FitStatus)
    # and objects (Rotation, tested in its own file, test_rotation_object.py).
    assert classes == set(registry.CLASSES)
    assert set(registry.REGISTRY) == functions
    assert set(public) == functions | classes, "public names that are neither"


@pytest.mark.parametrize("name", list(registry.REGISTRY))
def test_registry_entry_matches_the_function(name):
    entry = registry.REGISTRY[name]
    params = list(inspect.signature(entry.fn).parameters.values())
    # The entry's arguments: the leading positional parameters, in order, then any
    # keyword-only data arguments (`weights`), in signature order.
    positional = [p.name for p in params if p.kind == p.POSITIONAL_OR_KEYWORD]
    keyword = [p.name for p in params if p.kind == p.KEYWORD_ONLY]
    names = [a.name for a in entry.args]
    lead = [n for n in names if n in positional]
    assert lead == positional[: len(lead)], name
    rest = names[len(lead) :]
    assert rest == [n for n in keyword if n in rest], name
    for key in entry.options:
        assert key in {p.name for p in params}, f"{name}: no option {key}"
    args = registry.example(entry)
    for i, arg in registry.array_args(entry):
        assert np.shape(args[i]) == registry.KINDS[arg.kind].core, (name, arg.name)
    batched = registry.example(entry, (2, 3))
    for i, arg in registry.array_args(entry):
        core = registry.KINDS[arg.kind].core
        want = ((2, 3) if arg.batch else ()) + core
        assert np.shape(batched[i]) == want, (name, arg.name)
    # The stated outputs: trailing shapes and kind, from the traced call.
    if entry.outputs is None:
        return
    out = jax.eval_shape(entry, *args) if entry.jit else entry(*args)
    leaves = jax.tree_util.tree_leaves(out)
    assert len(leaves) == len(entry.outputs), name
    extra = tuple(entry.options.get("shape", ()))
    for leaf, shape in zip(leaves, entry.outputs, strict=True):
        assert leaf.shape == extra + shape, (name, leaf.shape, shape)
        kind = {"b": "bool", "i": "int", "c": "complex", "f": "float"}[np.dtype(leaf.dtype).kind]
        assert kind == entry.out, (name, kind, entry.out)
