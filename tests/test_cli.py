"""The `jaxrot` command line.

A few runs go end to end through a fresh process (`python -m jaxrot`, run by runpy once per
case in one subprocess, and the console script when installed) to check exit codes, stdin
and the absence of tracebacks; the many
small cases call `jaxrot._tools._cli.main(argv)` in-process, which is the same code path without
paying for a fresh `import jax` each time.
"""

import io
import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxrot._tools._cli import main

# Runs `python -m jaxrot` (runpy, as `-m` does) once per case inside one fresh process, so
# that the end-to-end runs pay for one `import jax`: argv, a real text stdin (bytes under
# it), the exit code from SystemExit, stdout and stderr, and the traceback that Python
# would print for an exception that escapes. A JSON list of cases in, of results out.
DRIVER = r"""
import contextlib, io, json, runpy, sys, traceback
cases = json.loads(sys.stdin.read())
results = []
for argv, stdin in cases:
    out, err = io.StringIO(), io.StringIO()
    sys.argv = ["jaxrot", *argv]
    sys.stdin = io.TextIOWrapper(io.BytesIO((stdin or "").encode()), encoding="utf-8")
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            runpy.run_module("jaxrot", run_name="__main__", alter_sys=True)
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            if not isinstance(e.code, int) and e.code is not None:
                print(e.code, file=sys.stderr)
        except BaseException:
            traceback.print_exc()
            code = 1
    results.append([code, out.getvalue(), err.getvalue()])
sys.__stdout__.write(json.dumps(results))
"""


def run_many(*cases):
    """`python -m jaxrot ARGS` for each (ARGS, stdin) case, in one subprocess on the CPU:
    a CompletedProcess-like (returncode, stdout, stderr) per case."""
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    proc = subprocess.run(
        [sys.executable, "-c", DRIVER],
        input=json.dumps([[list(args), stdin] for args, stdin in cases]),
        capture_output=True,
        text=True,
        env=env,
        timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return [
        subprocess.CompletedProcess(args, c, o, e)
        for (args, _), (c, o, e) in zip(cases, json.loads(proc.stdout), strict=True)
    ]


def call(capsys, monkeypatch, *args, stdin=None):
    """`main(args)` in-process: (exit code, stdout, stderr)."""
    if stdin is not None:
        monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def numbers(text):
    return np.array([float(t) for t in text.split()])


# --------------------------------------------------------------------------------------
# Subprocess runs
# --------------------------------------------------------------------------------------


_ANGLES = [[10.0, 20.0, 30.0], [-5.0, 0.0, 90.0], [170.0, -80.0, 3.0]]
# identify: the aerospace frame rotation (yaw, pitch, roll) read from JSON on stdin.
_R_AERO = Rotation.from_euler("ZYX", [30, 20, 10], degrees=True).inv().as_matrix()
# One of each path (our checks, stdin, argparse); test_bad_input covers the rest. The
# JSON is nested beyond Python's recursion limit, which must not be an internal error.
_DEEP = "[" * 100_000 + "]" * 100_000
_BAD_RUNS = (
    (["convert", "--from", "euler:xyz", "--to", "quat", "10", "20"], ""),  # wrong count
    (["convert", "--from", "matrix", "--to", "quat", "-"], _DEEP),
    (["frobnicate"], ""),
)
SUBPROCESS_CASES = (
    (["convert", "--from", "euler:xyz", "--to", "quat", "--degrees", "10", "20", "30"], None),
    (["--help"], None),
    (["convert", "--help"], None),
    *_BAD_RUNS,
    (
        ["convert", "--from", "euler:zyx", "--to", "matrix", "--degrees", "--json", "-"],
        json.dumps(_ANGLES),
    ),
    (
        ["identify", "--matrix", "-", "--degrees", "--json"],
        json.dumps({"matrix": _R_AERO.tolist(), "angles": [30, 20, 10]}),
    ),
)


@pytest.fixture(scope="module")
def subprocess_runs():
    """The end-to-end runs of the tests below, all in one subprocess."""
    return run_many(*SUBPROCESS_CASES)


def test_subprocess_convert_and_help(subprocess_runs):
    r = subprocess_runs[0]
    assert r.returncode == 0, r.stderr
    xyzw = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_quat(canonical=True)
    np.testing.assert_allclose(numbers(r.stdout), np.roll(xyzw, 1), atol=1e-11)

    r = subprocess_runs[1]
    assert r.returncode == 0
    assert "examples:" in r.stdout and "jaxrot convert --from euler:xyz" in r.stdout
    r = subprocess_runs[2]
    assert r.returncode == 0 and "euler:SEQ" in r.stdout and "quat-xyzw" in r.stdout


def test_subprocess_bad_input_is_one_line_exit_2(subprocess_runs):
    for k, (args, _) in enumerate(_BAD_RUNS):
        r = subprocess_runs[3 + k]
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert r.stdout == ""
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "Traceback" not in r.stderr and "error" in r.stderr


def test_subprocess_json_stdin_batch_and_identify(subprocess_runs):
    r = subprocess_runs[6]
    assert r.returncode == 0, r.stderr
    got = np.array(json.loads(r.stdout)["result"])
    want = Rotation.from_euler("zyx", _ANGLES, degrees=True).as_matrix()
    np.testing.assert_allclose(got, want, atol=1e-14)

    r = subprocess_runs[7]
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["found"]
    assert {(m["seq"], m["active"], m["negated"]) for m in d["matches"]} == {
        ("ZYX", False, False),
        ("zyx", True, True),
    }


def test_console_script():
    exe = shutil.which("jaxrot", path=os.path.dirname(sys.executable))
    if exe is None:
        pytest.skip("the `jaxrot` console script is not installed next to this Python")
    r = subprocess.run(
        [exe, "identify", "--matrix", "1 0 0 0 0 -1 0 1 0", "--angles", "0 0 90", "--degrees"],
        capture_output=True,
        text=True,
        env=dict(os.environ, JAX_PLATFORMS="cpu"),
        timeout=120,
    )
    # R1(90°) from angles (0, 0, 90): "zyx"-type sequences ending in x match.
    assert r.returncode == 0, r.stderr
    assert "reproduce R" in r.stdout and 'jaxrot.euler_to_matrix(angles, "zyx"' in r.stdout


# --------------------------------------------------------------------------------------
# In-process: conversions
# --------------------------------------------------------------------------------------

ANGLES_DEG = [25.0, -40.0, 110.0]


def scipy_as(rep, rot, degrees):
    """The reference output of `--to rep` for a SciPy rotation."""
    if rep == "quat":
        return np.roll(rot.as_quat(canonical=True), 1)
    if rep == "quat-xyzw":
        return rot.as_quat(canonical=True)
    if rep == "matrix":
        return rot.as_matrix().reshape(-1)
    if rep == "rotvec":
        return rot.as_rotvec(degrees=degrees)
    if rep == "axis-angle":
        v = rot.as_rotvec()
        angle = np.linalg.norm(v)
        return np.append(v / angle, np.rad2deg(angle) if degrees else angle)
    if rep.startswith("euler:"):
        return rot.as_euler(rep[6:], degrees=degrees)
    raise AssertionError(rep)


@pytest.mark.parametrize(
    "rep", ["quat", "quat-xyzw", "matrix", "rotvec", "axis-angle", "euler:ZXZ", "euler:yxz"]
)
def test_convert_to_and_back(capsys, monkeypatch, rep):
    rot = Rotation.from_euler("xyz", ANGLES_DEG, degrees=True)
    base = ["--from", "euler:xyz", "--degrees", "--precision", "17"]
    code, out, err = call(capsys, monkeypatch, "convert", *base, "--to", rep, *map(str, ANGLES_DEG))
    assert code == 0, err
    got = numbers(out)
    np.testing.assert_allclose(got, scipy_as(rep, rot, True), atol=1e-10)
    # ... and back to the Euler angles we started from.
    code, out, err = call(
        capsys,
        monkeypatch,
        "convert",
        "--from",
        rep,
        "--to",
        "euler:xyz",
        "--degrees",
        "--precision",
        "17",
        *map(str, got),
    )
    assert code == 0, err
    np.testing.assert_allclose(numbers(out), ANGLES_DEG, atol=1e-9)


def test_convert_negative_numbers_and_separators(capsys, monkeypatch):
    want = np.roll(Rotation.from_euler("xyz", [-10, 20, -30], degrees=True).as_quat(True), 1)
    for values in (
        ["-10", "20", "-30"],  # plain negative tokens
        ["--", "-10", "20", "-30"],  # after the `--` separator
        ["-1e1", "2e1", "-3.0e+1"],  # scientific notation (argparse alone rejects these)
        ["-10,20,-30"],  # one token with commas
        ["[-10, 20, -30]"],  # pasted as a list
    ):
        code, out, err = call(
            capsys,
            monkeypatch,
            "convert",
            "--from",
            "euler:xyz",
            "--to",
            "quat",
            "--degrees",
            *values,
        )
        assert code == 0, (values, err)
        np.testing.assert_allclose(numbers(out), want, atol=1e-11)


def test_convert_matrix_text_and_json_shapes(capsys, monkeypatch):
    R = Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix()
    code, out, _ = call(
        capsys,
        monkeypatch,
        "convert",
        "--from",
        "matrix",
        "--to",
        "rotvec",
        *(repr(float(v)) for v in R.reshape(-1)),
    )
    assert code == 0
    np.testing.assert_allclose(numbers(out), [0.3, -0.2, 0.9], atol=1e-11)
    # Text output of a matrix: three rows of three.
    code, out, _ = call(
        capsys, monkeypatch, "convert", "--from", "rotvec", "--to", "matrix", "0.3", "-0.2", "0.9"
    )
    rows = out.strip().splitlines()
    assert len(rows) == 3 and all(len(r.split()) == 3 for r in rows)
    np.testing.assert_allclose(numbers(out).reshape(3, 3), R, atol=1e-11)
    # JSON in: a 3x3 nested list, a batch of them, or flat rows of 9.
    for stdin, shape in (
        (json.dumps(R.tolist()), (3,)),
        (json.dumps([R.tolist(), R.T.tolist()]), (2, 3)),
        (json.dumps([R.reshape(-1).tolist()] * 4), (4, 3)),
    ):
        code, out, err = call(
            capsys,
            monkeypatch,
            "convert",
            "--from",
            "matrix",
            "--to",
            "rotvec",
            "--json",
            "-",
            stdin=stdin,
        )
        assert code == 0, err
        assert np.shape(json.loads(out)["result"]) == shape


def test_convert_rejects_non_rotation_unless_projected(capsys, monkeypatch):
    M = ["1", "0", "0", "0", "1", "0", "0", "0", "-1"]  # a reflection
    code, out, err = call(capsys, monkeypatch, "convert", "--from", "matrix", "--to", "quat", *M)
    assert code == 2 and "not a rotation" in err and "--project" in err
    R = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix()
    noisy = (R + 1e-3).reshape(-1)
    code, out, err = call(
        capsys,
        monkeypatch,
        "convert",
        "--from",
        "matrix",
        "--to",
        "rotvec",
        "--project",
        *map(str, noisy),
    )
    assert code == 0, err
    np.testing.assert_allclose(numbers(out), [0.1, 0.2, 0.3], atol=5e-3)


# --------------------------------------------------------------------------------------
# In-process: identify and errors
# --------------------------------------------------------------------------------------


def test_identify_table_and_exit_status(capsys, monkeypatch):
    # The notes' R3(κ) R2(φ) R1(ω) printed with 4 decimals, angles in degrees.
    R = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    printed = " ".join(f"{v:.4f}" for v in R.reshape(-1))
    args = ["identify", "--matrix", printed, "--angles", "10 20 30", "--degrees"]
    code, out, _ = call(capsys, monkeypatch, *args)
    assert code == 1 and "NO convention" in out  # rounded: outside the default atol
    code, out, _ = call(capsys, monkeypatch, *args, "--atol", "1e-3")
    assert code == 0
    assert 'jaxrot.euler_to_matrix(angles, "xyz", degrees=True)' in out.splitlines()[2]
    code, out, _ = call(capsys, monkeypatch, *args, "--atol", "1e-3", "--all")
    assert code == 0 and len(out.strip().splitlines()) == 97


def test_identify_misprint(capsys, monkeypatch):
    R = Rotation.from_euler("ZYX", [40, -25, 60], degrees=True).as_matrix()
    R[2, 1] = -R[2, 1]
    code, out, _ = call(
        capsys,
        monkeypatch,
        "identify",
        "--matrix",
        " ".join(repr(float(v)) for v in R.reshape(-1)),
        "--angles",
        "40 -25 60",
        "--degrees",
        "--json",
    )
    assert code == 1
    d = json.loads(out)
    assert not d["found"] and not d["is_rotation"]
    assert (d["nearest"]["seq"], d["nearest"]["mismatched_entries"]) == ("ZYX", ["r32"])


@pytest.mark.parametrize(
    "args, stdin, message",
    [
        (["convert", "--from", "quat", "--to", "matrix", "1", "0", "0"], None, "needs 4 numbers"),
        (["convert", "--from", "matrix", "--to", "quat", "1", "0", "0"], None, "9 numbers"),
        (["convert", "--from", "euler", "--to", "quat", "1", "2", "3"], None, "euler:xyz"),
        (["convert", "--from", "euler:XyZ", "--to", "quat", "1", "2", "3"], None, "sequence"),
        (["convert", "--from", "quat", "--to", "rotvec:x", "1", "0", "0", "0"], None, "suffix"),
        (["convert", "--from", "quat", "--to", "matrix", "1", "0", "0", "nope"], None, "number"),
        (["convert", "--from", "quat", "--to", "matrix", "0", "0", "0", "0"], None, "zero quat"),
        (["convert", "--from", "quat", "--to", "matrix"], None, "no numbers"),
        (["convert", "--from", "quat", "--to", "matrix", "-"], "[1, 2", "not valid JSON"),
        (["convert", "--from", "quat", "--to", "matrix", "-"], '["a", 1]', "not a number"),
        (["convert", "--from", "quat", "--to", "matrix", "-"], "[[1, 0], [0, 1]]", "4 numbers"),
        (["convert", "--from", "quat", "--to", "matrix", "1", "-", "0"], None, "only value"),
        (["convert", "--from", "quat", "1", "0", "0", "0"], None, "--to"),
        (["identify", "--angles", "1 2 3"], None, "--matrix"),
        (["identify", "--matrix", "1 0 0 0 1 0 0 0 1"], None, "--angles"),
        (["identify", "--matrix", "1 0 0 0 1 0 0 0", "--angles", "1 2 3"], None, "9 numbers"),
        (["identify", "--matrix", "-", "--angles", "-"], "{}", "only one"),
        (["identify", "--matrix", "-"], '{"matrix": [1], "angle": [1, 2, 3]}', "unknown keys"),
        (
            ["convert", "--from", "quat", "--to", "quat", "--precision", "x", "1"],
            None,
            "--precision",
        ),
        ([], None, "COMMAND"),
    ],
)
def test_bad_input(capsys, monkeypatch, args, stdin, message):
    code, out, err = call(capsys, monkeypatch, *args, stdin=stdin)
    assert code == 2, (out, err)
    assert out == ""
    if args:
        assert len(err.strip().splitlines()) == 1, err
    assert message in err
    assert "Traceback" not in err


def test_non_finite_input_and_bad_atol_are_bad_input(capsys):
    from jaxrot._tools._cli import main

    matrix = "1 0 0 0 nan 0 0 0 1"
    assert main(["identify", "--matrix", matrix, "--angles", "0 0 0"]) == 2
    assert "not a finite number" in capsys.readouterr().err
    identity = "1 0 0 0 1 0 0 0 1"
    assert main(["identify", "--matrix", identity, "--angles", "0 0 0", "--atol", "-1"]) == 2
    assert "argument --atol: must be a finite number >= 0" in capsys.readouterr().err
    assert main(["convert", "--from", "quat", "--to", "matrix", "1", "inf", "0", "0"]) == 2


# --------------------------------------------------------------------------------------
# In-process: input is numbers and nothing else
# --------------------------------------------------------------------------------------


def assert_bad(code, out, err, *needles):
    """Exit 2, nothing on stdout, one line on stderr that contains every needle."""
    assert code == 2, (code, out, err)
    assert out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and "internal error" not in err, err
    for needle in needles:
        assert needle in err, (needle, err)


ROTVEC_STDIN = ["convert", "--from", "rotvec", "--to", "quat", "-"]


@pytest.mark.parametrize("depth", [33, 200, 990, 5_000, 100_000])
def test_deeply_nested_json_is_bad_input(capsys, monkeypatch, depth):
    # Below Python's recursion limit the walker stops it, above it the JSON parser does:
    # both are bad input, whatever the depth. Also inside identify's {"matrix": ...}.
    deep = "[" * depth + "]" * depth
    assert_bad(*call(capsys, monkeypatch, *ROTVEC_STDIN, stdin=deep), "nested too deeply")
    code, out, err = call(
        capsys, monkeypatch, "identify", "--matrix", "-", stdin='{"matrix": ' + deep + "}"
    )
    assert_bad(code, out, err, "nested too deeply")


@pytest.mark.parametrize(
    "stdin, message",
    [
        ("[true, false, true]", "true"),
        ("[1, 0, false]", "false"),
        ('["1", "2", "3"]', "string '1'"),
        ("[1, null, 3]", "null"),
        ('[1, 2, {"x": 3}]', "object"),
        ('{"x": [1, 2, 3]}', "object"),
        ("[[1, 2, 3], [4, 5]]", "different lengths"),
        ("[[1, 2, 3], 4]", "mixes numbers and lists"),
        ("[NaN, 0, 0]", "NaN"),
        ("[0, -Infinity, 0]", "-Infinity"),
        ("[1e400, 0, 0]", "1e400"),
        ("[1" + "0" * 5000 + ", 0, 0]", "not a finite number"),
    ],
)
def test_json_holds_only_finite_numbers(capsys, monkeypatch, stdin, message):
    assert_bad(*call(capsys, monkeypatch, *ROTVEC_STDIN, stdin=stdin), message)
    # The same walker reads identify's matrix and angles (an object there is read as
    # {"matrix": ..., "angles": ...}).
    if stdin.startswith("{"):
        message = "unknown keys"
    code, out, err = call(
        capsys,
        monkeypatch,
        "identify",
        "--matrix",
        "1 0 0 0 1 0 0 0 1",
        "--angles",
        "-",
        stdin=stdin,
    )
    assert_bad(code, out, err, message)


def test_json_numbers_of_every_form_are_read(capsys, monkeypatch):
    # ints, floats, exponents, negative zero, the smallest subnormal: all plain numbers.
    stdin = "[[0, -0.0, 1e-3], [5e-324, -2, 1.5E+0], [3, 0.25, -1e-300]]"
    code, out, err = call(capsys, monkeypatch, *ROTVEC_STDIN[:-1], "--json", "-", stdin=stdin)
    assert code == 0, err
    v = np.array([[0, -0.0, 1e-3], [5e-324, -2, 1.5], [3, 0.25, -1e-300]])
    want = np.roll(Rotation.from_rotvec(v).as_quat(canonical=True), 1, axis=-1)
    np.testing.assert_allclose(json.loads(out)["result"], want, atol=1e-15)


@pytest.mark.parametrize(
    "token, message",
    [
        ("1_0", "not a number"),
        ("0x10", "not a number"),
        ("1e", "not a number"),
        ("１", "not a number"),  # a fullwidth digit, which float() would take
        ("true", "not a number"),
        ("inf", "not a finite number"),
        ("-Infinity", "not a finite number"),
        ("nan", "not a finite number"),
        ("1e400", "outside the float64 range"),
    ],
)
def test_text_numbers_are_plain_decimals(capsys, monkeypatch, token, message):
    code, out, err = call(
        capsys, monkeypatch, "convert", "--from", "rotvec", "--to", "quat", "0", token, "0"
    )
    assert_bad(code, out, err, message, repr(token.strip()))


def test_text_numbers_accepted_forms(capsys, monkeypatch):
    code, out, err = call(
        capsys, monkeypatch, "convert", "--from", "rotvec", "--to", "quat", "+.5", "2.", "-1E-1"
    )
    assert code == 0, err
    want = np.roll(Rotation.from_rotvec([0.5, 2.0, -0.1]).as_quat(canonical=True), 1)
    np.testing.assert_allclose(numbers(out), want, atol=1e-11)


# --------------------------------------------------------------------------------------
# In-process: options with a value name the option when the value is wrong
# --------------------------------------------------------------------------------------

QUAT_ARGS = ["convert", "--from", "quat", "--to", "quat"]
IDENTITY = "1 0 0 0 1 0 0 0 1"


@pytest.mark.parametrize("value", ["-3", "0", "18", "1.5", "x", "", "1e3", "99999999999"])
def test_bad_precision_names_the_option(capsys, monkeypatch, value):
    code, out, err = call(capsys, monkeypatch, *QUAT_ARGS, "--precision", value, "1", "0", "0", "0")
    assert_bad(code, out, err, "argument --precision", "1 to 17")


def test_precision_range_ends(capsys, monkeypatch):
    q = ["0.3", "-0.5", "0.7", "0.1"]
    for n in (1, 5, 17):
        code, out, err = call(capsys, monkeypatch, *QUAT_ARGS, "--precision", str(n), *q)
        assert code == 0, err
        for v in out.split():
            digits = v.lstrip("-").replace(".", "").split("e")[0].lstrip("0")
            assert 1 <= len(digits) <= n, (n, v)
        want = np.array([float(t) for t in q])
        want /= np.linalg.norm(want)
        np.testing.assert_allclose(numbers(out), want, rtol=max(10.0 ** (1 - n), 1e-15))


@pytest.mark.parametrize("value", ["-1", "-1e-300", "nan", "inf", "-inf", "x", "1e400", ""])
@pytest.mark.parametrize("command", ["convert", "identify"])
def test_bad_atol_names_the_option(capsys, monkeypatch, command, value):
    if command == "convert":
        args = ["convert", "--from", "matrix", "--to", "quat", "--atol", value, *IDENTITY.split()]
    else:
        args = ["identify", "--matrix", IDENTITY, "--angles", "0 0 0", "--atol", value]
    assert_bad(*call(capsys, monkeypatch, *args), "argument --atol", ">= 0")


def test_atol_zero_is_an_exact_match(capsys, monkeypatch):
    code, out, err = call(
        capsys, monkeypatch, "identify", "--matrix", IDENTITY, "--angles", "0 0 0", "--atol", "0"
    )
    assert code == 0, err
    assert "within atol=0" in out
    code, out, err = call(
        capsys,
        monkeypatch,
        "identify",
        "--matrix",
        "1 0 0 0 1 0 0 0 0.9999",
        "--angles",
        "0 0 0",
        "--atol",
        "0",
    )
    assert code == 1 and "NO convention" in out


# --------------------------------------------------------------------------------------
# In-process: a result that is not finite is bad input, naming what is wrong
# --------------------------------------------------------------------------------------

ALL_REPS = ["quat", "quat-xyzw", "matrix", "rotvec", "axis-angle", "euler:zyx", "euler:XZX"]


@pytest.mark.parametrize("dst", ALL_REPS)
def test_undefined_input_gives_exit_2_for_every_output(capsys, monkeypatch, dst):
    # The zero quaternion and the zero axis have no rotation; the library gives NaN for
    # them, and the CLI must say which input and why instead of printing NaN (or exiting 0).
    cases = [
        ("quat", [[1, 0, 0, 0], [0, 0, 0, 0], [0, 0.6, 0.8, 0]], "#2 of 3", "zero quaternion"),
        ("quat-xyzw", [0, 0, 0, 0], "the input", "zero quaternion"),
        ("axis-angle", [[0, 0, 1, 0.5], [0, 0, 0, 0.5]], "#2 of 2", "zero vector"),
    ]
    for src, x, where, why in cases:
        code, out, err = call(
            capsys, monkeypatch, "convert", "--from", src, "--to", dst, "-", stdin=json.dumps(x)
        )
        assert_bad(code, out, err, where, why)
    code, out, err = call(
        capsys, monkeypatch, "convert", "--from", "quat", "--to", dst, "--json", "0", "0", "0", "0"
    )
    assert_bad(code, out, err, "zero quaternion")


NOT_UNIQUE = {
    "zero": np.zeros((3, 3)),
    "rank 1": np.outer([1.0, 2.0, 3.0], [0.0, 1.0, 0.0]),
    "reflection": np.diag([1.0, 1.0, -1.0]),
}


@pytest.mark.parametrize("name", list(NOT_UNIQUE))
def test_project_without_a_unique_nearest_rotation_is_exit_2(capsys, monkeypatch, name):
    """`--project` of a matrix whose nearest rotation is not unique must not print one:
    `project_to_rotation` gives NaN for it and the CLI turns that into exit 2."""
    M = NOT_UNIQUE[name]
    args = ["convert", "--from", "matrix", "--to", "quat", "--project"]
    code, out, err = call(capsys, monkeypatch, *args, *map(repr, M.reshape(-1).tolist()))
    assert_bad(code, out, err, "nearest rotation is not unique", "singular values")


SCALES = [
    5e-324,
    1e-310,
    2.2250738585072014e-308,
    1e-150,
    1.0,
    1e150,
    1e300,
    1.7976931348623157e308,
]


def test_any_representable_scale_of_quaternion_or_axis(capsys, monkeypatch):
    """A quaternion or an axis scaled by any positive float64 factor is the same rotation,
    from the smallest subnormal (which XLA on the CPU would flush to 0) to the largest
    finite number (whose square overflows)."""
    # Components +-1, so that every scaled input is exact (even 5e-324 * q).
    q = np.array([1.0, -1.0, 1.0, 1.0])
    axis = np.array([0.0, 1.0, -1.0])
    quats = np.array([s * q for s in SCALES])
    axes = np.array([s * axis for s in SCALES])
    want_q = np.tile(q / 2, (len(SCALES), 1))
    rv = 0.7 * axis / np.sqrt(2)
    want_aa = np.tile(np.roll(Rotation.from_rotvec(rv).as_quat(canonical=True), 1), (8, 1))
    aa = np.concatenate([axes, np.full((len(SCALES), 1), 0.7)], axis=-1)
    xyzw = np.roll(quats, -1, axis=-1)
    for src, x, expected in (
        ("quat", quats, want_q),
        ("quat-xyzw", xyzw, want_q),
        ("axis-angle", aa, want_aa),
    ):
        stdin = json.dumps(x.tolist())
        code, out, err = call(
            capsys,
            monkeypatch,
            "convert",
            "--from",
            src,
            "--to",
            "quat",
            "--json",
            "-",
            stdin=stdin,
        )
        assert code == 0, err
        np.testing.assert_allclose(json.loads(out)["result"], expected, atol=1e-15)


# --------------------------------------------------------------------------------------
# In-process: gimbal lock notes (stderr), exit status 0
# --------------------------------------------------------------------------------------

SEQS = ["xyz", "xzy", "yxz", "yzx", "zxy", "zyx", "xyx", "xzx", "yxy", "yzy", "zxz", "zyz"]
SEQS += [s.upper() for s in SEQS]
NOTE = re.compile(
    r"the (input|output) euler:(\w+) angles \((\S+), (\S+), (\S+)\) are at gimbal lock .*"
    r"only first ([-+]) third = (\S+) (deg|rad) is determined"
)


@pytest.mark.parametrize("degrees", [True, False], ids=["deg", "rad"])
def test_gimbal_lock_note_names_the_combination(capsys, monkeypatch, degrees):
    unit = 1.0 if degrees else np.pi / 180
    flag = ["--degrees"] if degrees else []
    for k, seq in enumerate(SEQS):
        proper = seq[0].lower() == seq[2].lower()
        mid = (0.0 if k % 2 else 180.0) if proper else (90.0 if k % 2 else -90.0)
        a = np.array([30.0 + k, mid, -10.0 - 2 * k]) * unit
        # euler -> euler (the case): one note per side; euler -> quat: input only.
        code, out, err = call(
            capsys,
            monkeypatch,
            "convert",
            "--from",
            f"euler:{seq}",
            "--to",
            f"euler:{seq}",
            *flag,
            "--precision",
            "17",
            *map(repr, a.tolist()),
        )
        assert code == 0, err
        assert "note" not in out and len(out.split()) == 3  # stdout stays numbers only
        notes = [NOTE.search(line) for line in err.strip().splitlines()]
        assert len(notes) == 2 and all(notes), err
        assert [m[1] for m in notes] == ["input", "output"]
        for m in notes:
            v = np.array([float(m[3]), float(m[4]), float(m[5])])
            r = Rotation.from_euler(seq, v, degrees=degrees)
            t = 20.0 * unit
            # The named combination is the one that is determined: keeping it fixed keeps
            # the rotation, and the stated value with the third angle 0 is the rotation.
            keep = [t, 0, t] if m[6] == "-" else [t, 0, -t]
            same = Rotation.from_euler(seq, v + keep, degrees=degrees)
            assert (r.inv() * same).magnitude() < 1e-9, (seq, err)
            alone = Rotation.from_euler(seq, [float(m[7]), v[1], 0.0], degrees=degrees)
            assert (r.inv() * alone).magnitude() < 1e-9, (seq, err)
        assert "reported as 0" in err.splitlines()[1]
        np.testing.assert_allclose(
            Rotation.from_euler(seq, numbers(out), degrees=degrees).as_matrix(),
            Rotation.from_euler(seq, a, degrees=degrees).as_matrix(),
            atol=1e-12,
        )


def test_gimbal_lock_notes_batches_and_non_lock(capsys, monkeypatch):
    # Away from lock: no note at all.
    code, out, err = call(
        capsys, monkeypatch, "convert", "--from", "euler:ZYX", "--to", "euler:xyz", "30", "1", "1"
    )
    assert code == 0 and err == ""
    # Output-only lock: a quaternion whose xyz angles have middle angle 90 degrees.
    q = np.roll(Rotation.from_euler("xyz", [10, 90, 0], degrees=True).as_quat(), 1)
    code, out, err = call(
        capsys,
        monkeypatch,
        "convert",
        "--from",
        "quat",
        "--to",
        "euler:xyz",
        "--degrees",
        *map(repr, q.tolist()),
    )
    assert code == 0 and len(err.strip().splitlines()) == 1
    assert "output euler:xyz" in err and "reported as 0" in err
    # A batch: one line naming the locked triples.
    stdin = json.dumps([[10, 20, 30], [10, 90, 30], [5, -90, 0], [0, 0, 0]])
    code, out, err = call(
        capsys,
        monkeypatch,
        "convert",
        "--from",
        "euler:xyz",
        "--to",
        "quat",
        "--degrees",
        "--json",
        "-",
        stdin=stdin,
    )
    assert code == 0 and np.shape(json.loads(out)["result"]) == (4, 4)
    assert err.strip().splitlines() == [
        "jaxrot convert: note: 2 of 4 input euler:xyz triples are at gimbal lock (#2, #3; "
        "the first and third rotation axes line up): their first and third angles are not "
        "unique, only their sum or difference is"
    ]


# --------------------------------------------------------------------------------------
# In-process: identify recognises a rounded matrix
# --------------------------------------------------------------------------------------

README_MATRIX = "0.8138 0.4698 -0.3420  -0.4410 0.8826 0.1632  0.3785 0.0180 0.9254"


def test_identify_readme_matrix_rounding_note(capsys, monkeypatch):
    args = ["identify", "--degrees", "--angles", "30 20 10", "--matrix", README_MATRIX]
    code, out, err = call(capsys, monkeypatch, *args)
    assert code == 1, err
    lines = out.splitlines()
    assert lines[0].startswith("NO convention")
    assert lines[1].startswith("note:") and "rounding" in lines[1]
    assert "`--atol 5e-05` accepts them" in lines[1]
    assert "not a rotation" not in out  # explained by rounding: no typo warning
    code, out, err = call(capsys, monkeypatch, *args, "--atol", "5e-05")
    assert code == 0 and out.startswith("2 of 96") and "warning" not in out and "note" not in out


@pytest.mark.parametrize("decimals", [2, 3, 4, 5, 6, 7])
def test_identify_rounding_note_suggests_an_atol_that_matches(capsys, monkeypatch, decimals):
    """Random rotations, random conventions, matrix printed with `decimals` decimals and
    angles with one decimal in degrees (or four in radians): the note appears, its `--atol`
    makes the true convention match, and exact or wrong data get no note."""
    rng = np.random.default_rng(decimals)
    for trial in range(4):
        seq = SEQS[rng.integers(len(SEQS))]
        degrees = bool(trial % 2)
        a = rng.uniform(-80, 80, 3)
        a_text = " ".join(f"{v:.1f}" if degrees else f"{np.radians(v):.4f}" for v in a)
        a_used = np.array([float(t) for t in a_text.split()])
        # The matrix is from slightly different (unrounded) angles: angle rounding counts.
        R = Rotation.from_euler(seq, a if degrees else np.radians(a), degrees=degrees)
        m_text = " ".join(f"{v:.{decimals}f}" for v in R.as_matrix().reshape(-1))
        flag = ["--degrees"] if degrees else []
        base = ["identify", *flag, "--angles", a_text, "--matrix", m_text, "--json"]
        code, out, err = call(capsys, monkeypatch, *base)
        d = json.loads(out)
        exact = Rotation.from_euler(seq, a_used, degrees=degrees).as_matrix()
        if code == 0:  # already within the default tolerance: no note needed
            assert d["rounding"] is None
            continue
        assert d["rounding"] is not None, (seq, d["summary"])
        atol = d["rounding"]["atol"]
        assert np.max(np.abs(exact - R.as_matrix())) <= atol + 0.5 * 10.0**-decimals
        code, out, err = call(capsys, monkeypatch, *base, "--atol", repr(atol))
        assert code == 0, out
        assert (seq, True, False) in {
            (m["seq"], m["active"], m["negated"]) for m in json.loads(out)["matches"]
        }
        # A wrong angle (a typo of 10 degrees) is not rounding: no note.
        wrong = a_used + [0, 10.0 if degrees else 0.17, 0]
        w_text = " ".join(repr(float(v)) for v in wrong)
        code, out, err = call(capsys, monkeypatch, *base[:-1], "--json", "--angles", w_text)
        assert code == 1, err
        assert json.loads(out)["rounding"] is None


def test_identify_rounding_note_exact_entries_and_json_stdin(capsys, monkeypatch):
    # Entries written as whole numbers are exact: no rounding note for a wrong matrix.
    code, out, err = call(
        capsys, monkeypatch, "identify", "--matrix", "0 -1 0 1 0 0 0 0 1", "--angles", "0 0 1"
    )
    assert code == 1 and "note" not in out
    # JSON keeps the printed digits too.
    rows = [[float(t) for t in README_MATRIX.split()[3 * i : 3 * i + 3]] for i in range(3)]
    stdin = json.dumps({"matrix": rows, "angles": [30, 20, 10]})
    code, out, err = call(
        capsys, monkeypatch, "identify", "--matrix", "-", "--degrees", stdin=stdin
    )
    assert code == 1 and "`--atol 5e-05`" in out
