"""Run SciPy's own tests of `scipy.spatial.transform` against jaxrot's objects.

    python tools/scipy_suite/run.py [--min-pass-rate 0.98] [--keep DIR] [-k EXPR]

The test files are taken from the installed SciPy (`test_rotation.py`,
`test_rotation_groups.py`, `test_rotation_spline.py`, `test_rigid_transform.py`), copied
into a scratch folder beside `conftest.py` of this folder, which puts jaxrot's
`Rotation`, `Slerp`, `RotationSpline` and `RigidTransform` where the files import SciPy's
(see its docstring), and run with pytest on SciPy's NumPy backend (SciPy's own
`scipy.conftest` plugin provides the `xp` fixture).

Items that also pass when every one of those classes is a placeholder that raises (a
control run) test SciPy's internals, not jaxrot: they are left out of the count, and
reported. The control's verdict is kept in `control.json` under a hash of what it
depends on (SciPy's test files, this folder's conftest.py, the SciPy and NumPy versions)
and run again only when that hash changes (or with `--rerun-control`). Every other item
that does not pass must be listed, with its reason, in the table of `docs/scipy.md`
between the markers `<!-- scipy-suite: start -->` and `<!-- scipy-suite: end -->` (a row
per item id or pattern, `*` standing for any text). The run fails when an item fails
that the table does not list, when a row matches no failing item (a stale row), or when
the share of passing items is below `--min-pass-rate`.
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[1]
DOC = ROOT / "docs" / "scipy.md"
FILES = (
    "test_rotation.py",
    "test_rotation_groups.py",
    "test_rotation_spline.py",
    "test_rigid_transform.py",
)
START, END = "<!-- scipy-suite: start -->", "<!-- scipy-suite: end -->"
# The control run's verdict (the items that pass with every class a placeholder), kept
# with a key that hashes everything it depends on: SciPy's four test files, this folder's
# conftest.py (the placeholders), and the SciPy and NumPy versions. A run with another
# key runs the control again and rewrites the file. It saves CI the control run (about
# 75 CPU-s on the 2-core machine, 2026-12-24).
CONTROL_CACHE = HERE / "control.json"


def scipy_test_dir() -> pathlib.Path:
    import scipy.spatial.transform

    return pathlib.Path(scipy.spatial.transform.__file__).resolve().parent / "tests"


def control_key() -> str:
    """The hash of what the control run's outcome depends on (not on jaxrot)."""
    import numpy
    import scipy

    h = hashlib.sha256(f"scipy {scipy.__version__} numpy {numpy.__version__}".encode())
    for name in FILES:
        h.update((scipy_test_dir() / name).read_bytes())
    h.update((HERE / "conftest.py").read_bytes())
    return h.hexdigest()


def cached_control(key: str) -> list[str] | None:
    try:
        cache = json.loads(CONTROL_CACHE.read_text())
    except (OSError, ValueError):
        return None
    return cache["internal"] if cache.get("key") == key else None


def run_control(work: pathlib.Path, extra: list[str], key: str) -> list[str]:
    """The items that pass with every class a placeholder (they test SciPy's internals
    and are not counted); a full run (no `extra`) writes them to the cache."""
    control = run(work, extra, control=True)
    internal = sorted(i for i, o in control.items() if o == "passed")
    if not extra:
        CONTROL_CACHE.write_text(json.dumps({"key": key, "internal": internal}, indent=1) + "\n")
    return internal


def known_failures(text: str) -> list[tuple[str, str]]:
    """(pattern, reason) of each row of the table between the markers."""
    try:
        section = text.split(START, 1)[1].split(END, 1)[0]
    except IndexError:
        raise SystemExit(f"{DOC}: no section between {START} and {END}") from None
    rows = []
    for line in section.splitlines():
        m = re.match(r"\|\s*`([^`]+)`\s*\|\s*(.+?)\s*\|\s*$", line)
        if m:
            rows.append((m.group(1), m.group(2)))
    return rows


def matches(item: str, pattern: str) -> bool:
    """Whether `item` matches `pattern`, where `*` stands for any text (and nothing else is
    special: item ids have brackets)."""
    return re.fullmatch(".*".join(map(re.escape, pattern.split("*"))), item) is not None


def outcomes(junit: pathlib.Path) -> dict[str, str]:
    """item id -> "passed", "failed" or "skipped", from pytest's JUnit XML."""
    result = {}
    for case in ET.parse(junit).getroot().iter("testcase"):
        module, *cls = case.get("classname", "").split(".")
        if module:
            item = "::".join([f"{module}.py", *cls, case.get("name", "")])
        else:  # a file that could not be collected (imported)
            item = f"{case.get('name', '')}.py::(collection)"
        if case.find("failure") is not None or case.find("error") is not None:
            result[item] = "failed"
        elif case.find("skipped") is not None:
            result[item] = "skipped"
        else:
            result[item] = "passed"
    return result


def run(work: pathlib.Path, extra: list[str], *, control: bool) -> dict[str, str]:
    src = scipy_test_dir()
    for name in FILES:
        shutil.copy(src / name, work / name)
    shutil.copy(HERE / "conftest.py", work / "conftest.py")
    (work / "pytest.ini").write_text("[pytest]\n")
    env = {k: v for k, v in os.environ.items() if k != "SCIPY_ARRAY_API"}
    # Each SciPy test calls jaxrot eagerly on new shapes, so the run is mostly XLA
    # compiling tiny programs: LLVM's optimisations off, as in jaxrot's own suite.
    env["XLA_FLAGS"] = "--xla_backend_optimization_level=0 --xla_cpu_use_fusion_emitters=false"
    # the run's folder is elsewhere: relative entries of PYTHONPATH would point nowhere
    paths = env.get("PYTHONPATH", "").split(os.pathsep)
    env["PYTHONPATH"] = os.pathsep.join(str(pathlib.Path(p).resolve()) for p in paths if p)
    env["JAXROT_SCIPY_SUITE_CONTROL"] = "1" if control else "0"
    junit = work / ("junit_control.xml" if control else "junit.xml")
    cmd = [sys.executable, "-m", "pytest", "-p", "scipy.conftest", "-p", "no:cacheprovider"]
    cmd += [
        "-q",
        # two workers, as the 2-core CI machine has (pytest-xdist is a test extra)
        "-n",
        "2",
        "-W",
        "ignore",
        "--continue-on-collection-errors",
        f"--junitxml={junit}",
        *extra,
        *FILES,
    ]
    proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True)
    if not junit.exists():
        sys.stdout.write(proc.stdout[-5000:] + proc.stderr[-5000:])
        raise SystemExit("the SciPy suite did not run (no JUnit report)")
    return outcomes(junit)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--min-pass-rate", type=float, default=0.98)
    parser.add_argument("--keep", type=pathlib.Path, help="run in this folder and keep it")
    parser.add_argument("-k", dest="keyword", help="pytest -k expression (a partial run)")
    parser.add_argument(
        "--rerun-control", action="store_true", help="run the control even if its cache is valid"
    )
    parser.add_argument(
        "--control-only", action="store_true", help="run the control, write its cache, stop"
    )
    args = parser.parse_args(argv)
    extra = ["-k", args.keyword] if args.keyword else []
    key = control_key()
    if args.control_only:
        with tempfile.TemporaryDirectory() as tmp:
            internal = run_control(pathlib.Path(tmp), [], key)
        print(f"control run: {len(internal)} items pass without jaxrot's classes")
        return 0
    internal = None if args.rerun_control or args.keyword else cached_control(key)
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or pathlib.Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        result = run(work, extra, control=False)
        if internal is None:
            internal = run_control(work, extra, key)
        else:
            print(f"control run: its verdict is cached ({CONTROL_CACHE.name}, key {key[:12]})")
    result = {i: o for i, o in result.items() if i not in internal}

    rows = known_failures(DOC.read_text())
    not_passing = {item: o for item, o in result.items() if o != "passed"}
    matched = collections.Counter()
    unlisted = []
    for item in sorted(not_passing):
        hits = [p for p, _ in rows if matches(item, p)]
        if hits:
            matched[hits[0]] += 1
        else:
            unlisted.append(item)
    stale = [p for p, _ in rows if not any(matches(i, p) for i in not_passing)]

    print("file                      items  passed  failed  skipped")
    for name in FILES:
        o = collections.Counter(v for k, v in result.items() if k.startswith(name + "::"))
        print(f"{name:25} {sum(o.values()):5d} {o['passed']:7d} {o['failed']:7d} {o['skipped']:8d}")
    total = len(result)
    passed = total - len(not_passing)
    rate = passed / total if total else 0.0
    print(f"all                       {total:5d} {passed:7d}   pass rate {100 * rate:.1f} %")
    print(f"(not counted: {len(internal)} items that pass without jaxrot's classes)")
    for pattern, reason in rows:
        print(f"  {matched[pattern]:4d} not passing: {pattern} ({reason})")
    ok = True
    if unlisted:
        ok = False
        print(f"\n{len(unlisted)} items do not pass and are not listed in {DOC.name}:")
        for item in unlisted:
            print(f"  {not_passing[item]:8} {item}")
    if stale and not args.keyword:
        ok = False
        print(f"\n{len(stale)} rows of {DOC.name} match no item that fails (stale):")
        for p in stale:
            print(f"  {p}")
    if rate < args.min_pass_rate and not args.keyword:
        ok = False
        print(f"\npass rate {100 * rate:.1f} % is below {100 * args.min_pass_rate:.1f} %")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
