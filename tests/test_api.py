"""API hygiene: exports, docstrings, keyword-only options, jaxtyping annotations.

These checks read the public API of `jaxrot` as a user sees it, so a new public function
is checked the moment it is exported.
"""

import importlib.util
import inspect
import pathlib
import re
import sys
import types

import jaxtyping
import numpy as np
import pytest

import jaxrot

PUBLIC = sorted(jaxrot.__all__)
FUNCTIONS = [n for n in PUBLIC if inspect.isfunction(getattr(jaxrot, n))]
CLASSES = [n for n in PUBLIC if inspect.isclass(getattr(jaxrot, n))]

# Parameters with a default that are arguments, not options (see
# test_options_are_keyword_only): `dyadic(x, u)`, `quat_random(key, (3,))`,
# `euler_to_matrix(a, "zyx")`. `weights` and `dtype` are options: keyword-only.
POSITIONAL_OPTIONS = {"seq", "u", "shape"}
# SciPy's signatures, kept where jaxrot offers SciPy's function:
# `Rotation.align_vectors(a, b, weights=None, return_sensitivity=False)`, and
# `Rotation.mean(weights=None)`, kept by `average_rotations(rotations, weights=None)`.
SCIPY_POSITIONAL = {("align_vectors", "weights"), ("average_rotations", "weights")}
# Required parameters that are not arrays (so need no jaxtyping annotation).
NON_ARRAY_PARAMETERS = {"key", "num_nodes", "relative", "rotation", "rotations", "so3"}
JAXTYPING = re.compile(r"\b(Float|Shaped|Bool|Int|Integer|UInt|Real|Num|Inexact|Complex|Key)\[")
IDENTITY = re.compile(r"=|≅|≤|≥|\\cong|\\le|\\ge|\\in")
SHAPES = re.compile(r"\(\.\.\.|shape")
DOCS = pathlib.Path(__file__).resolve().parents[1] / "docs"


def test_all_is_complete_and_exists():
    assert len(PUBLIC) == len(set(PUBLIC)), "duplicate names in __all__"
    missing = [n for n in PUBLIC if not hasattr(jaxrot, n)]
    assert not missing, f"in __all__ but not defined: {missing}"
    unlisted = [
        n
        for n, v in vars(jaxrot).items()
        if not n.startswith("_") and not isinstance(v, types.ModuleType) and n not in PUBLIC
    ]
    assert not unlisted, f"public names missing from __all__: {unlisted}"
    # Every name comes from a private module (one file per concept).
    for n in PUBLIC:
        mod = getattr(getattr(jaxrot, n), "__module__", "")
        assert mod.startswith("jaxrot._"), f"{n} is defined in {mod}"


@pytest.mark.parametrize("name", FUNCTIONS)
def test_function_docstring(name):
    fn = getattr(jaxrot, name)
    doc = inspect.getdoc(fn)
    assert doc, f"{name} has no docstring"
    summary = doc.split("\n\n")[0]
    assert summary.strip() and summary.rstrip().endswith("."), f"{name}: no summary sentence"
    body = doc[len(summary) :]
    if inspect.signature(fn).parameters:
        assert "**Arguments:**" in body, f"{name}: no **Arguments:** section"
    assert "**Returns:**" in body, f"{name}: no **Returns:** section"
    assert SHAPES.search(doc), f"{name}: docstring names no shape, e.g. `(..., 4)`"
    # The convention, written as an identity (or inequality): there is math in the text
    # before the argument list, not only prose.
    intro = doc.split("**Arguments:**")[0]
    assert IDENTITY.search(intro), f"{name}: no identity (=, ≅, ≥, ...) states the convention"


@pytest.mark.parametrize("name", CLASSES)
def test_class_docstring(name):
    cls = getattr(jaxrot, name)
    doc = inspect.getdoc(cls)
    assert doc and doc.split("\n\n")[0].rstrip().endswith("."), f"{name}: no summary sentence"
    fields = getattr(cls, "__dataclass_fields__", None) or getattr(cls, "__annotations__", {})
    for field in fields:
        if not field.startswith("_"):
            assert f"`{field}`" in doc, f"{name}: field `{field}` is not documented"


# Objects (`jaxrot._objects`): classes whose methods are API, documented as functions are.
OBJECTS = [n for n in CLASSES if getattr(jaxrot, n).__module__.startswith("jaxrot._objects")]


@pytest.mark.parametrize("name", OBJECTS)
def test_object_methods_documented(name):
    """Every public method, constructor and property of an object has a summary
    sentence; methods have **Returns:**, and **Arguments:** when they take any."""
    cls = getattr(jaxrot, name)
    public = [m for m in vars(cls) if not m.startswith("_") or m == "__call__"]
    assert public, f"{name}: no public methods"
    for member in public:
        raw = inspect.getattr_static(cls, member)
        fn = raw.fget if isinstance(raw, property) else getattr(raw, "__func__", raw)
        doc = inspect.getdoc(fn)
        assert doc and doc.split("\n\n")[0].rstrip().endswith("."), f"{name}.{member}: no summary"
        if isinstance(raw, property):
            continue
        params = [p for p in inspect.signature(fn).parameters if p not in ("self", "cls")]
        assert "**Returns:**" in doc, f"{name}.{member}: no **Returns:** section"
        if params:
            assert "**Arguments:**" in doc, f"{name}.{member}: no **Arguments:** section"
            for p in params:
                assert f"`{p}`" in doc.split("**Returns:**")[0], f"{name}.{member}: `{p}`"


@pytest.mark.parametrize("name", FUNCTIONS)
def test_options_are_keyword_only(name):
    """Every option is keyword-only. The rule: a parameter is an *argument* (positional)
    when the result is a function of its value as data, and an *option* (keyword-only)
    when it steers how the result is computed or reported. Arguments are the arrays (`q`,
    `R`, `angles`, slerp's `t`), also when they have a neutral default: `u` of `dyadic`
    (default `x`) and `weights` (default uniform); the batch `shape` of `quat_identity`
    and `quat_random` (what is made, as in `jnp.zeros(shape)`); and the convention `seq`,
    read as part of the call (`euler_to_matrix(a, "zyx")`, as in SciPy). Options are the
    rest: units (`degrees`), `dtype`, `frame`, tolerances (`atol`, `rtol`), flags
    (`center`, `with_scale`, ...), and the fit's `loss`, `solver` and friends."""
    sig = inspect.signature(getattr(jaxrot, name))
    for p in sig.parameters.values():
        assert p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD), f"{name}(*{p.name})"
        if p.default is not p.empty and p.name not in POSITIONAL_OPTIONS:
            if (name, p.name) in SCIPY_POSITIONAL:
                assert p.kind == p.POSITIONAL_OR_KEYWORD, f"{name}: `{p.name}` as in SciPy"
                continue
            assert p.kind == p.KEYWORD_ONLY, f"{name}: option `{p.name}` must be keyword-only"


# The input annotations of the array arguments (see docs/api.md): the container type only,
# so that our own dtype and shape checks give the error (fitting keeps jaxtyping shapes).
ARRAY_INPUTS = {"RealArrayLike", "RealArrayLike | None", "ComplexArrayLike"}
STRING_OPTIONS = {"seq", "frame", "loss", "group"}


@pytest.mark.parametrize("name", FUNCTIONS)
def test_jaxtyping_annotations(name):
    """Array arguments are `RealArrayLike` (or jaxtyping), flags `Flag`, tolerances
    `Tolerance`; returns are jaxtyping types with their shapes. The suite runs under the
    jaxtyping import hook (`test_import_hook_is_active`), so these are all checked."""
    fn = getattr(jaxrot, name)
    sig = inspect.signature(fn)
    for p in sig.parameters.values():
        ann = p.annotation if isinstance(p.annotation, str) else repr(p.annotation)
        assert p.annotation is not p.empty, f"{name}: `{p.name}` has no annotation"
        if p.name in NON_ARRAY_PARAMETERS:
            continue
        if isinstance(p.default, bool):
            if not fn.__module__.startswith("jaxrot._fitting"):
                assert ann == "Flag", f"{name}: flag `{p.name}: {ann}` is not `Flag`"
        elif p.name in ("atol", "rtol"):
            if not fn.__module__.startswith("jaxrot._fitting"):
                assert ann == "Tolerance", f"{name}: `{p.name}: {ann}` is not `Tolerance`"
        elif p.name in STRING_OPTIONS:
            assert "str" in ann, f"{name}: `{p.name}: {ann}`"
        elif p.kind != p.KEYWORD_ONLY and p.name not in POSITIONAL_OPTIONS - {"u", "weights"}:
            assert ann in ARRAY_INPUTS or JAXTYPING.search(ann), (
                f"{name}: `{p.name}: {ann}` is neither an array input alias nor jaxtyping"
            )
    ret = sig.return_annotation
    assert ret is not sig.empty, f"{name}: no return annotation"
    ret = ret if isinstance(ret, str) else repr(ret)
    assert JAXTYPING.search(ret) or ret in RETURN_CLASSES, f"{name}: returns `{ret}`"


def test_annotations_accept_documented_inputs():
    """Under the hook: broadcasting batches, lists, Python ints, real input to
    `so2_from_complex`, NumPy bools and float32 tolerances all pass the annotations."""
    q5, q = np.tile([1.0, 0.0, 0.0, 0.0], (5, 1)), np.array([0.0, 1.0, 0.0, 0.0])
    assert jaxrot.quat_multiply(q5, q).shape == (5, 4)
    assert jaxrot.quat_multiply(q, q5).shape == (5, 4)
    assert jaxrot.quat_rotate(q5[:, None], np.ones((3, 3))).shape == (5, 3, 3)
    assert jaxrot.quat_slerp(q5, q, np.linspace(0, 1, 5)).shape == (5, 4)
    assert jaxrot.quat_slerp(q, q, 0.5).shape == (4,)
    assert jaxrot.axis_angle_to_matrix([0, 0, 1], np.zeros((2, 3))).shape == (2, 3, 3, 3)
    assert jaxrot.quat_to_matrix([1, 0, 0, 0]).shape == (3, 3)
    assert jaxrot.quat_to_matrix((1.0, 0.0, 0.0, 0.0)).shape == (3, 3)
    assert jaxrot.euler_to_matrix([[1, 2, 3]], "zyx").shape == (1, 3, 3)
    assert jaxrot.rx(1).shape == (3, 3) and jaxrot.rx(np.int64(1)).shape == (3, 3)
    assert jaxrot.so2_from_complex(np.array([1.0, 2.0])).shape == (2, 2, 2)
    assert jaxrot.so2_from_complex(1j).shape == (2, 2)
    assert jaxrot.rz(90, degrees=np.bool_(True)).shape == (3, 3)
    assert jaxrot.is_rotation(np.eye(3), atol=np.float32(1e-3))
    assert jaxrot.quat_identity(3, dtype=np.float32).shape == (3, 4)


# Returns that are not arrays: result classes and other libraries' objects.
RETURN_CLASSES = {"EulerIdentification", "Rotation", "RigidTransform", "jaxlie.SO3", "FitResult"}


def test_import_hook_is_active():
    """The suite runs jaxrot under jaxtyping + beartype (tests/_annotation_hook.py, loaded
    by pyproject's addopts): a string angle is rejected by the annotation check, before
    our own conversion; every annotated function at the top level of a jaxrot module
    (private ones included) and every annotated method of its classes is wrapped, and
    dataclass fields are checked on construction."""
    with pytest.raises(jaxtyping.TypeCheckError, match=r"parameter 'angle'"):
        jaxrot.rx("a")
    for n in FUNCTIONS:
        fn = getattr(jaxrot, n)
        assert inspect.unwrap(fn) is not fn, f"{n} is not wrapped by the import hook"
    n_checked = 0
    for mod_name, mod in list(sys.modules.items()):
        if mod_name != "jaxrot" and not mod_name.startswith("jaxrot."):
            continue
        for name, obj in vars(mod).items():
            defined_here = getattr(obj, "__module__", None) == mod_name
            if inspect.isfunction(obj) and defined_here and obj.__annotations__:
                assert inspect.unwrap(obj) is not obj, f"{mod_name}.{name} is not checked"
                n_checked += 1
    assert n_checked > 150, n_checked
    rot = jaxrot.Rotation
    assert inspect.unwrap(rot.as_euler) is not rot.as_euler
    assert inspect.unwrap(vars(rot)["from_quat"].__func__) is not vars(rot)["from_quat"].__func__
    with pytest.raises(jaxtyping.TypeCheckError):
        jaxrot.Rotation([1.0, 0.0, 0.0, 0.0], normalize="yes")  # `normalize: Flag`
    # A return annotation is checked too: a wrong trailing shape would fail here.
    assert jaxrot.quat_to_matrix([1, 0, 0, 0]).shape == (3, 3)


def test_api_reference_lists_everything():
    # docs/api.md is expanded by the mkdocs hook docs/hooks/api_reference.py.
    hook = DOCS / "hooks" / "api_reference.py"
    if not hook.exists():
        pytest.skip("docs/hooks/api_reference.py not present")
    spec = importlib.util.spec_from_file_location("api_reference", hook)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.PLACEHOLDER in (DOCS / "api.md").read_text()
    text = module.api_markdown()
    listed = re.findall(r"^::: jaxrot\.(\w+)$", text, flags=re.M)
    assert sorted(listed) == PUBLIC


def test_private_modules_have_docstrings():
    for mod in {getattr(jaxrot, n).__module__ for n in PUBLIC}:
        assert inspect.getdoc(__import__(mod, fromlist=["_"])), f"{mod} has no docstring"


# The public submodule `jaxrot.manifold`: the same rules for its names.
MANIFOLD = sorted(jaxrot.manifold.__all__)
MANIFOLD_FUNCTIONS = [n for n in MANIFOLD if inspect.isfunction(getattr(jaxrot.manifold, n))]
MANIFOLD_CLASSES = [n for n in MANIFOLD if inspect.isclass(getattr(jaxrot.manifold, n))]
# `least_squares(residual_fn, x0, args=None, ...)`: `args` is data passed to the function,
# an argument (positional), as in `optimistix.least_squares(fn, solver, y0, args=None)`.
MANIFOLD_POSITIONAL = {("least_squares", "args")}


def test_manifold_exports():
    """Every public name of `jaxrot.manifold` is in its `__all__`, defined in the private
    room `jaxrot._manifold`, and documented on docs/manifold.md by a `:::` block."""
    m = jaxrot.manifold
    assert MANIFOLD and len(MANIFOLD) == len(set(MANIFOLD))
    unlisted = [n for n in vars(m) if not n.startswith("_") and n not in MANIFOLD]
    assert not unlisted, f"public names of jaxrot.manifold missing from __all__: {unlisted}"
    page = (DOCS / "manifold.md").read_text()
    assert sorted(MANIFOLD_FUNCTIONS + MANIFOLD_CLASSES) == MANIFOLD
    for n in MANIFOLD:
        fn = getattr(m, n)
        assert fn.__module__.startswith("jaxrot._manifold."), f"{n} is defined in {fn.__module__}"
        if n in MANIFOLD_FUNCTIONS:
            assert inspect.unwrap(fn) is not fn, f"manifold.{n} is not wrapped by the import hook"
        assert re.search(rf"^::: jaxrot\.manifold\.{n}$", page, flags=re.M), f"{n} undocumented"


@pytest.mark.parametrize("name", MANIFOLD_CLASSES)
def test_manifold_class_docstring(name):
    cls = getattr(jaxrot.manifold, name)
    doc = inspect.getdoc(cls)
    assert doc and doc.split("\n\n")[0].rstrip().endswith("."), f"{name}: no summary sentence"
    for field in getattr(cls, "__dataclass_fields__", {}):
        if not field.startswith("_"):
            assert f"`{field}`" in doc, f"{name}: field `{field}` is not documented"


@pytest.mark.parametrize("name", MANIFOLD_FUNCTIONS)
def test_manifold_function_docstring_and_options(name):
    fn = getattr(jaxrot.manifold, name)
    doc = inspect.getdoc(fn)
    summary = doc.split("\n\n")[0]
    assert summary.rstrip().endswith("."), f"manifold.{name}: no summary sentence"
    assert "**Arguments:**" in doc and "**Returns:**" in doc, name
    assert SHAPES.search(doc), f"manifold.{name}: docstring names no shape"
    assert IDENTITY.search(doc.split("**Arguments:**")[0]), f"manifold.{name}: no identity"
    sig = inspect.signature(fn)
    for p in sig.parameters.values():
        assert p.annotation is not p.empty, f"manifold.{name}: `{p.name}` has no annotation"
        assert f"`{p.name}`" in doc.split("**Returns:**")[0], f"manifold.{name}: `{p.name}`"
        assert p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD), f"{name}(*{p.name})"
        if p.default is not p.empty and (name, p.name) not in MANIFOLD_POSITIONAL:
            assert p.kind == p.KEYWORD_ONLY, f"manifold.{name}: option `{p.name}`"
    assert sig.return_annotation is not sig.empty, f"manifold.{name}: no return annotation"
