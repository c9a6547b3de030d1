"""API hygiene: exports, docstrings, keyword-only options, jaxtyping annotations.

These checks read the public API of `jaxrot` as a user sees it, so a new public function
is checked the moment it is exported.
"""

import importlib.util
import inspect
import pathlib
import re
import types

import pytest

import jaxrot

PUBLIC = sorted(jaxrot.__all__)
FUNCTIONS = [n for n in PUBLIC if inspect.isfunction(getattr(jaxrot, n))]
CLASSES = [n for n in PUBLIC if inspect.isclass(getattr(jaxrot, n))]

# Options that the contract lets callers pass positionally (`euler_to_matrix(a, "zyx")`,
# `dyadic(x, u)`, `quat_mean(q, w)`, `quat_identity((3,), dtype)`).
POSITIONAL_OPTIONS = {"seq", "u", "weights", "shape", "dtype"}
# Required parameters that are not arrays (so need no jaxtyping annotation).
NON_ARRAY_PARAMETERS = {"key", "rotation", "so3"}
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


@pytest.mark.parametrize("name", FUNCTIONS)
def test_options_are_keyword_only(name):
    sig = inspect.signature(getattr(jaxrot, name))
    for p in sig.parameters.values():
        assert p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD), f"{name}(*{p.name})"
        if p.default is not p.empty and p.name not in POSITIONAL_OPTIONS:
            assert p.kind == p.KEYWORD_ONLY, f"{name}: option `{p.name}` must be keyword-only"


@pytest.mark.parametrize("name", FUNCTIONS)
def test_jaxtyping_annotations(name):
    sig = inspect.signature(getattr(jaxrot, name))
    for p in sig.parameters.values():
        if p.kind == p.KEYWORD_ONLY or p.name in POSITIONAL_OPTIONS | NON_ARRAY_PARAMETERS:
            continue
        ann = p.annotation if isinstance(p.annotation, str) else repr(p.annotation)
        assert p.annotation is not p.empty, f"{name}: `{p.name}` has no annotation"
        assert JAXTYPING.search(ann), f"{name}: `{p.name}: {ann}` is not a jaxtyping annotation"
    assert sig.return_annotation is not sig.empty, f"{name}: no return annotation"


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
