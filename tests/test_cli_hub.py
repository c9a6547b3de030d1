"""The conversion table of `jaxrot convert` (`jaxrot._tools._cli_hub`), and the console
examples of docs/cli.md and README.md run as written."""

import io
import json
import pathlib
import re
import shlex
import sys

import jax
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxrot._representations._quaternion import matrix_to_quat, quat_canonicalize, quat_to_matrix
from jaxrot._tools._cli import main
from jaxrot._tools._cli_hub import (
    BY_NAME,
    MATRIX,
    REPRESENTATIONS,
    _from_matrix,
    _to_matrix,
    convert,
    parse_rep,
)
from jaxrot._tools._cli_input import InputError

ROOT = pathlib.Path(__file__).resolve().parents[1]
# A generic rotation: angle below pi, Euler angles away from gimbal lock.
ROT = Rotation.from_rotvec([0.4, -0.9, 1.3])


def call(capsys, monkeypatch, argv, stdin=None):
    if stdin is not None:
        monkeypatch.setattr(sys, "stdin", io.StringIO(stdin))
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def seq_of(rep):
    return "YXZ" if rep.sequence else None


# --------------------------------------------------------------------------------------
# The table
# --------------------------------------------------------------------------------------


def test_every_entry_is_listed_named_and_parsed(capsys, monkeypatch):
    code, out, _ = call(capsys, monkeypatch, ["convert", "--help"])
    assert code == 0
    for rep in REPRESENTATIONS:
        first, *rest = rep.help
        assert re.search(rf"^  {re.escape(rep.label)} +{re.escape(first)}$", out, re.M), rep
        for line in rest:
            assert re.search(rf"^ +{re.escape(line)}$", out, re.M), line
        for name in (rep.name, *rep.aliases, rep.name.upper()):
            text = f"{name}:zyx" if rep.sequence else name
            assert parse_rep(text) == (rep, "zyx" if rep.sequence else None)
        with pytest.raises(InputError, match="axis sequence" if rep.sequence else "no ':'"):
            parse_rep(rep.name if rep.sequence else f"{rep.name}:xyz")
    with pytest.raises(InputError) as info:
        parse_rep("nope")
    assert str(info.value).endswith(", ".join(r.label for r in REPRESENTATIONS))


@pytest.mark.parametrize("degrees", [False, True], ids=["rad", "deg"])
def test_every_pair_converts_and_returns(degrees):
    """From every entry to every entry (through the quaternion, or the matrix when one
    side is the matrix) and back to the matrix: the rotation we started from."""
    R = ROT.as_matrix()
    matrix = BY_NAME[MATRIX]
    with jax.enable_x64(True):
        for src in REPRESENTATIONS:
            x = convert(matrix, None, src, seq_of(src), R, degrees)
            assert x.shape == src.shape
            for dst in REPRESENTATIONS:
                out = convert(src, seq_of(src), dst, seq_of(dst), x, degrees)
                assert out.shape == dst.shape, (src.name, dst.name)
                back = convert(dst, seq_of(dst), matrix, None, out, degrees)
                np.testing.assert_allclose(back, R, atol=1e-12, err_msg=f"{src.name}->{dst.name}")


def test_direct_matrix_conversions_agree_with_the_hub():
    """An entry's direct matrix conversions give what its quaternion ones give."""
    R = ROT.as_matrix()
    with jax.enable_x64(True):
        q = quat_canonicalize(matrix_to_quat(R))
        for rep in REPRESENTATIONS:
            seq = seq_of(rep)
            x = rep.from_quat(q, seq, False)
            np.testing.assert_allclose(_from_matrix(rep, R, seq, False), x, atol=1e-12)
            via_quat = quat_to_matrix(rep.to_quat(x, seq, False))
            np.testing.assert_allclose(_to_matrix(rep, x, seq, False), via_quat, atol=1e-12)


def test_degrees_scale_only_the_angles():
    R = ROT.as_matrix()
    with jax.enable_x64(True):
        for rep in REPRESENTATIONS:
            rad = np.asarray(convert(BY_NAME[MATRIX], None, rep, seq_of(rep), R, False))
            deg = np.asarray(convert(BY_NAME[MATRIX], None, rep, seq_of(rep), R, True))
            ratio = {"rotvec": np.full(3, 180 / np.pi), "axis-angle": [1, 1, 1, 180 / np.pi]}
            ratio["euler"] = np.full(3, 180 / np.pi)
            np.testing.assert_allclose(deg, rad * ratio.get(rep.name, 1.0), rtol=1e-13, atol=1e-15)


# --------------------------------------------------------------------------------------
# The console examples of the docs, as written
# --------------------------------------------------------------------------------------


def console_examples(path):
    """(stdin or None, argv, expected lines, whether the output shown is cut by `...`)."""
    lines = path.read_text().splitlines()
    examples, i = [], 0
    while i < len(lines):
        if not lines[i].startswith("$ "):
            i += 1
            continue
        command = lines[i][2:]
        while command.endswith("\\"):
            i += 1
            command = command[:-1] + lines[i]
        i += 1
        shown = []
        while lines[i] != "```" and not lines[i].startswith("$ "):
            shown.append(lines[i])
            i += 1
        while shown and not shown[-1]:  # the blank line before the next command
            shown.pop()
        cut = shown[-1:] == ["..."]
        stdin = None
        m = re.fullmatch(r"echo '([^']*)' \| (.*)", command)
        if m:
            stdin, command = m[1], m[2]
        argv = shlex.split(command)
        assert argv[0] == "jaxrot", command
        examples.append((stdin, argv[1:], shown[:-1] if cut else shown, cut))
    return examples


CLI_DOC = console_examples(ROOT / "docs" / "cli.md")


def test_the_docs_have_examples():
    assert len(CLI_DOC) >= 10
    gimbal = ["convert", "--from", "euler:ZYX", "--to", "euler:ZYX"]
    assert any(argv[:5] == gimbal for _, argv, _, _ in CLI_DOC)


@pytest.mark.parametrize("stdin, argv, shown, cut", CLI_DOC, ids=lambda v: None)
def test_cli_doc_console_examples(capsys, monkeypatch, stdin, argv, shown, cut):
    """Every console block of docs/cli.md prints what it shows (stdout, then stderr)."""
    code, out, err = call(capsys, monkeypatch, argv, stdin)
    got = (out + err).splitlines()
    if "--json" in argv:  # full precision: the last digit may differ by platform
        assert len(got) == len(shown) == 1
        got, shown = json.loads(got[0]), json.loads(shown[0])
        np.testing.assert_allclose(got.pop("result"), shown.pop("result"), rtol=1e-15)
    assert (got[: len(shown)] if cut else got) == shown
    if any("error:" in line for line in shown):
        assert code == 2
    elif argv[0] == "convert":
        assert code == 0


def test_gimbal_lock_example_notes_on_stderr(capsys, monkeypatch):
    # The newcomer case: numbers on stdout, one note per side on stderr, exit 0.
    argv = ["convert", "--from", "euler:ZYX", "--to", "euler:ZYX", "--degrees", "30", "90", "10"]
    code, out, err = call(capsys, monkeypatch, argv)
    assert (code, out) == (0, "20 90 0\n")
    notes = err.splitlines()
    assert len(notes) == 2 and all(n.startswith("jaxrot convert: note: the ") for n in notes)
    assert "input euler:ZYX angles (30, 90, 10) are at gimbal lock" in notes[0]
    assert "only first - third = 20 deg is determined" in notes[1]


def test_readme_identify_example(capsys, monkeypatch):
    """README's `jaxrot identify` as written matches; without its `--atol` the output
    says that the error is rounding and which `--atol` accepts it."""
    readme = (ROOT / "README.md").read_text()
    m = re.search(r"jaxrot identify (.*?\\\n.*?)\n", readme)
    argv = ["identify", *shlex.split(m[1].replace("\\\n", " "))]
    assert "--atol" in argv
    code, out, _ = call(capsys, monkeypatch, argv)
    assert code == 0 and out.startswith("2 of 96 candidate conventions")
    k = argv.index("--atol")
    code, out, _ = call(capsys, monkeypatch, argv[:k] + argv[k + 2 :])
    assert code == 1
    note = out.splitlines()[1]
    assert note.startswith("note:") and "rounding, not a wrong convention" in note
    suggested = re.search(r"`--atol (\S+)` accepts", note)[1]
    code, out, _ = call(capsys, monkeypatch, [*argv[:k], *argv[k + 2 :], "--atol", suggested])
    assert code == 0 and out.startswith("2 of 96")
