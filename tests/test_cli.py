"""The `jaxrot` command line.

A few runs go through a real subprocess (`python -m jaxrot`, and the console script when
installed) to check exit codes, stdin and the absence of tracebacks end to end; the many
small cases call `jaxrot._cli.main(argv)` in-process, which is the same code path without
paying for a fresh `import jax` each time.
"""

import io
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxrot._cli import main


def run(*args, stdin=None):
    """`python -m jaxrot ARGS` in a subprocess, on the CPU."""
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run(
        [sys.executable, "-m", "jaxrot", *args],
        input=stdin,
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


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


def test_subprocess_convert_and_help():
    r = run("convert", "--from", "euler:xyz", "--to", "quat", "--degrees", "10", "20", "30")
    assert r.returncode == 0, r.stderr
    xyzw = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_quat(canonical=True)
    np.testing.assert_allclose(numbers(r.stdout), np.roll(xyzw, 1), atol=1e-11)

    r = run("--help")
    assert r.returncode == 0
    assert "examples:" in r.stdout and "jaxrot convert --from euler:xyz" in r.stdout
    r = run("convert", "--help")
    assert r.returncode == 0 and "euler:SEQ" in r.stdout and "quat-xyzw" in r.stdout


def test_subprocess_bad_input_is_one_line_exit_2():
    # One of each path (our checks, stdin, argparse); test_bad_input covers the rest.
    for args in (
        ["convert", "--from", "euler:xyz", "--to", "quat", "10", "20"],  # wrong count
        ["convert", "--from", "matrix", "--to", "quat", "-"],  # bad JSON (stdin below)
        ["frobnicate"],
    ):
        r = run(*args, stdin="{not json")
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert r.stdout == ""
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "Traceback" not in r.stderr and "error" in r.stderr


def test_subprocess_json_stdin_batch_and_identify():
    angles = [[10.0, 20.0, 30.0], [-5.0, 0.0, 90.0], [170.0, -80.0, 3.0]]
    r = run(
        "convert",
        "--from",
        "euler:zyx",
        "--to",
        "matrix",
        "--degrees",
        "--json",
        "-",
        stdin=json.dumps(angles),
    )
    assert r.returncode == 0, r.stderr
    got = np.array(json.loads(r.stdout)["result"])
    want = Rotation.from_euler("zyx", angles, degrees=True).as_matrix()
    np.testing.assert_allclose(got, want, atol=1e-14)

    # identify: the aerospace frame rotation (yaw, pitch, roll) read from JSON on stdin.
    R = Rotation.from_euler("ZYX", [30, 20, 10], degrees=True).inv().as_matrix()
    stdin = json.dumps({"matrix": R.tolist(), "angles": [30, 20, 10]})
    r = run("identify", "--matrix", "-", "--degrees", "--json", stdin=stdin)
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
        (["convert", "--from", "quat", "--to", "matrix", "0", "0", "0", "0"], None, "NaN"),
        (["convert", "--from", "quat", "--to", "matrix"], None, "no numbers"),
        (["convert", "--from", "quat", "--to", "matrix", "-"], "[1, 2", "not valid JSON"),
        (["convert", "--from", "quat", "--to", "matrix", "-"], '["a", 1]', "numbers"),
        (["convert", "--from", "quat", "--to", "matrix", "-"], "[[1, 0], [0, 1]]", "4 numbers"),
        (["convert", "--from", "quat", "--to", "matrix", "1", "-", "0"], None, "only value"),
        (["convert", "--from", "quat", "1", "0", "0", "0"], None, "--to"),
        (["identify", "--angles", "1 2 3"], None, "--matrix"),
        (["identify", "--matrix", "1 0 0 0 1 0 0 0 1"], None, "--angles"),
        (["identify", "--matrix", "1 0 0 0 1 0 0 0", "--angles", "1 2 3"], None, "9 numbers"),
        (["identify", "--matrix", "-", "--angles", "-"], "{}", "only one"),
        (["identify", "--matrix", "-"], '{"matrix": [1], "angle": [1, 2, 3]}', "unknown keys"),
        (["convert", "--from", "quat", "--to", "quat", "--precision", "x", "1"], None, "invalid"),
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
    from jaxrot._cli import main

    matrix = "1 0 0 0 nan 0 0 0 1"
    assert main(["identify", "--matrix", matrix, "--angles", "0 0 0"]) == 2
    assert "not a finite number" in capsys.readouterr().err
    identity = "1 0 0 0 1 0 0 0 1"
    assert main(["identify", "--matrix", identity, "--angles", "0 0 0", "--atol", "-1"]) == 2
    assert "--atol must be a positive number" in capsys.readouterr().err
    assert main(["convert", "--from", "quat", "--to", "matrix", "1", "inf", "0", "0"]) == 2
