"""The code on the doc pages runs: every ```python block of README.md and docs/*.md, and
every `$ jaxrot ...` example of a ```console block, whose printed output must match.

The python blocks of a page run in order in one namespace, as a reader would paste them,
with the users' default configuration (float64 off) at the start of every page and the
imports the pages assume (`import jax`, `jax.numpy as jnp`, `numpy as np`, `jaxrot`);
they run in one subprocess, so nothing the pages configure leaks into the suite.
"""

import json
import os
import pathlib
import re
import shlex
import subprocess
import sys
import textwrap

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


SKIP = "<!-- not run by tests/test_docs.py"


def _blocks(path, lang):
    """(line number, code) of every fenced block of language `lang` on a page, except the
    blocks right after a `<!-- not run by tests/test_docs.py: REASON -->` comment."""
    out, code, start, previous = [], None, 0, ""
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if code is None and line.strip() == f"```{lang}" and not previous.startswith(SKIP):
            code, start = [], i + 1
        elif code is not None and line.strip() == "```":
            out.append((start, "\n".join(code) + "\n"))
            code = None
        elif code is not None:
            code.append(line)
        if line.strip():
            previous = line.strip()
    return out


RUNNER = textwrap.dedent(
    r"""
    import json, sys, traceback
    import jax

    PREAMBLE = "import jax\nimport jax.numpy as jnp\nimport numpy as np\nimport jaxrot\n"
    pages = json.load(sys.stdin)
    failures = {}
    for page, blocks in pages.items():
        jax.clear_caches()  # pages are independent: one page's programs in memory at a time
        jax.config.update("jax_enable_x64", False)
        namespace = {"__name__": "__doc_page__"}
        exec(PREAMBLE, namespace)
        for line, code in blocks:
            try:
                exec(compile(code, f"{page}:{line}", "exec"), namespace)
            except Exception:
                failures[f"{page}:{line}"] = traceback.format_exc(limit=3)
                break
    print(json.dumps(failures))
    """
)


def test_python_blocks_of_every_page_run():
    pages = {str(p.relative_to(ROOT)): _blocks(p, "python") for p in PAGES if _blocks(p, "python")}
    assert len(pages) >= 5, pages.keys()  # the pages with code are found
    env = dict(os.environ, MPLBACKEND="Agg", JAX_PLATFORMS="cpu")
    env.pop("JAX_ENABLE_X64", None)  # the users' defaults, not the suite's rules
    env.pop("JAX_NUMPY_RANK_PROMOTION", None)
    proc = subprocess.run(
        [sys.executable, "-c", RUNNER],
        input=json.dumps(pages),
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    failures = json.loads(proc.stdout.strip().splitlines()[-1])
    assert not failures, "\n\n".join(f"{k}\n{v}" for k, v in failures.items())


def _console_examples():
    """(page:line, command, stdin, expected lines) of every `$ jaxrot` example."""
    out = []
    for page in PAGES:
        for start, code in _blocks(page, "console"):
            lines = code.splitlines()
            i = 0
            while i < len(lines):
                if not lines[i].startswith("$ "):
                    i += 1
                    continue
                cmd, at = lines[i][2:], start + i
                while cmd.endswith("\\"):
                    i += 1
                    cmd = cmd[:-1] + " " + lines[i].strip()
                i += 1
                expected = []
                while i < len(lines) and not lines[i].startswith("$ "):
                    expected.append(lines[i])
                    i += 1
                while expected and not expected[-1].strip():
                    expected.pop()
                out.append((f"{page.relative_to(ROOT)}:{at}", cmd, expected))
    return out


CONSOLE = _console_examples()


def test_console_examples_are_found():
    assert len(CONSOLE) >= 8, CONSOLE


def _run_cli(cmd):
    """Run one documented command line in-process; (exit code, stdout + stderr lines)."""
    from jaxrot._tools._cli import main

    stdin = None
    m = re.fullmatch(r"echo '(.*)' \| (jaxrot .*)", cmd)
    if m:
        stdin, cmd = m.group(1) + "\n", m.group(2)
    argv = shlex.split(cmd)
    assert argv[0] == "jaxrot", cmd
    return main, argv[1:], stdin


@pytest.mark.parametrize("where,cmd,expected", CONSOLE, ids=[c[0] for c in CONSOLE])
def test_console_example_prints_what_the_page_shows(where, cmd, expected, capsys, monkeypatch):
    import io

    main, argv, stdin = _run_cli(cmd)
    if stdin is not None:
        monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    main(argv)
    captured = capsys.readouterr()
    got = (captured.out + captured.err).rstrip("\n").splitlines()
    if expected and expected[-1] == "...":  # the page elides the rest
        expected = expected[:-1]
        got = got[: len(expected)]
    assert [g.rstrip() for g in got] == [e.rstrip() for e in expected], (where, cmd)


def _documented_signatures():
    """(page:line, name, text) of every `name(params)` in backticks on a page that is a
    signature of a public function (it has a `*`, or starts a row of a reference table, with
    its shapes), not an example call."""
    import jaxrot

    public = set(jaxrot.__all__)
    out = []
    for page in PAGES:
        for i, line in enumerate(page.read_text().splitlines(), 1):
            for m in re.finditer(r"`(\w+)\(([^`()]*)\)`", line):
                name, params = m.groups()
                # A reference table row: `name(...)` first, its shapes (`->`) after.
                in_table = line.startswith("| `" + name + "(") and "->" in line
                if name in public and ("*" in params or in_table):
                    out.append((f"{page.relative_to(ROOT)}:{i}", name, params))
    return out


def test_documented_signatures_are_the_real_ones():
    import ast
    import inspect

    import jaxrot

    found = _documented_signatures()
    assert len(found) >= 5, found
    wrong = []
    for where, name, params in found:
        try:
            doc = ast.parse(f"def f({params}): pass").body[0].args
        except SyntaxError:
            wrong.append(f"{where}: `{name}({params})` is not a signature")
            continue
        real = inspect.signature(getattr(jaxrot, name)).parameters
        doc_names = [a.arg for a in doc.posonlyargs + doc.args + doc.kwonlyargs]
        kwonly = {a.arg for a in doc.kwonlyargs}
        defaults = dict(
            zip([a.arg for a in doc.posonlyargs + doc.args][::-1], doc.defaults[::-1], strict=False)
        )
        defaults.update(
            {a.arg: d for a, d in zip(doc.kwonlyargs, doc.kw_defaults, strict=True) if d}
        )
        problems = []
        if doc_names != list(real):
            problems.append(f"parameters {doc_names} != {list(real)}")
        for p in real.values():
            if p.name not in doc_names:
                continue
            if (p.kind is p.KEYWORD_ONLY) != (p.name in kwonly):
                problems.append(f"`{p.name}` keyword-only is {p.kind is p.KEYWORD_ONLY}")
            if p.name in defaults and p.default is not p.empty:
                try:
                    shown = ast.literal_eval(defaults[p.name])
                except ValueError:  # a name (`jnp.float32`): not checked
                    shown = p.default
                if shown != p.default:
                    problems.append(f"`{p.name}` defaults to {p.default!r}")
            elif p.name in defaults:
                problems.append(f"`{p.name}` has no default")
        if problems:
            wrong.append(f"{where}: `{name}({params})`: " + "; ".join(problems))
    assert not wrong, "\n".join(wrong)


def test_index_lists_the_test_extras():
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]["test"]
    names = {re.split(r"[<>=\[ ]", e)[0] for e in extras}
    line = next(x for x in (ROOT / "docs/index.md").read_text().splitlines() if '".[test]"' in x)
    listed = {n.strip() for n in line.split("# +")[1].split(",")}
    assert listed == names, (listed, names)
