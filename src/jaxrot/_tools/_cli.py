"""The `jaxrot` command line: convert between representations, identify conventions.

Run `jaxrot --help` (or `python -m jaxrot --help`). Everything is computed in float64
on the CPU. Bad input gives a one-line error on stderr and exit status 2, never a
traceback (set `JAXROT_DEBUG=1` to see one for an internal error).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from ._cli_hub import BY_NAME, MATRIX, convert, exact_rescale, help_lines, parse_rep
from ._cli_input import (
    NEGATIVE_NUMBER,
    InputError,
    json_array,
    precision,
    read_json_stdin,
    tolerance,
)
from ._cli_notes import no_result, print_text, rounding_note

_EPILOG_MAIN = """\
examples:
  jaxrot convert --from euler:xyz --to quat --degrees 10 20 30
  jaxrot convert --from quat --to matrix 0.7071 0 0 0.7071
  jaxrot convert --from axis-angle --to rotvec --degrees 0 0 1 90
  jaxrot convert --from matrix --to euler:ZYX --degrees  0 -1 0  1 0 0  0 0 1
  echo '[[10, 20, 30], [-5, 0, 90]]' | jaxrot convert --from euler:zyx --to quat --degrees -
  jaxrot identify --degrees --angles '10 20 30' --atol 1e-3 \\
      --matrix '0.8138 -0.4410 0.3785 0.4698 0.8826 0.0180 -0.3420 0.1632 0.9254'

run `jaxrot convert --help` or `jaxrot identify --help` for details.
"""


_REPRESENTATIONS = (
    "representations (--from / --to):\n"
    + help_lines()
    + """
Angles are in radians unless --degrees (which applies to Euler angles, the axis-angle
angle and the length of a rotation vector, on input and output). Rotations are active,
acting on column vectors x' = R @ x. Output quaternions have w >= 0.
"""
)

_EPILOG_CONVERT = (
    _REPRESENTATIONS
    + """
input:
  the numbers as arguments (plain decimals; negative numbers are fine: `... -10 20 30`;
  commas and brackets are ignored), or `-` to read JSON from stdin: one rotation (a list
  of numbers, or a 3x3 nested list for a matrix) or a batch (a list of those).

notes and errors:
  Euler angles at gimbal lock (input or output) get a note on stderr saying which
  combination of the first and third angles is determined; stdout and the exit status
  (0) stay as they are. An input without a rotation (a zero quaternion, a zero axis, or
  with --project a matrix whose nearest rotation is not unique) is an error, exit 2.

examples:
  jaxrot convert --from euler:xyz --to quat --degrees 10 20 30
  jaxrot convert --from quat --to euler:ZYX --degrees 0.9659 0 0 0.2588
  jaxrot convert --from matrix --to axis-angle  0 -1 0  1 0 0  0 0 1
  jaxrot convert --from rotvec --to quat-xyzw --json 0 0 1.5707963
  echo '[[1,0,0,0], [0,1,0,0]]' | jaxrot convert --from quat --to matrix -
"""
)

_EPILOG_IDENTIFY = """\
Tries all 96 readings of the angles (12 axis sequences x extrinsic/intrinsic x
object/reference-frame rotation (the transpose) x angles as given/negated) and prints
every one that reproduces the matrix, best first, with the jaxrot call that builds it.
When none does, it says so and prints the nearest candidates; if those are off by no
more than the rounding of the printed digits (half a unit in the last decimal of the
matrix entries, plus that of the angles), a note says so and which --atol accepts them.

The matrix is 9 numbers row-major, the angles 3 numbers in the order of the letters.
`--matrix -` reads JSON from stdin: a 3x3 matrix, a batch of them (then --angles must be
a batch too, or one triple for all), or an object {"matrix": ..., "angles": ...}.

exit status: 0 if some convention matches, 1 if none does, 2 for bad input,
3 for an internal error.

examples:
  jaxrot identify --matrix '0 -1 0 1 0 0 0 0 1' --angles '0 0 90' --degrees
  jaxrot identify --degrees --angles '10 20 30' --matrix \\
      '0.8138 -0.4410 0.3785  0.4698 0.8826 0.0180  -0.3420 0.1632 0.9254' --atol 1e-3
  echo '{"matrix": [[1,0,0],[0,0,-1],[0,1,0]], "angles": [90,0,0]}' \\
      | jaxrot identify --matrix - --degrees --json
"""

_MATRIX_ATOL = 1e-6


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise _UsageError(f"{self.prog}: error: {message} (see `{self.prog} --help`)")


# --------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------


def _cmd_convert(args) -> int:
    import jax
    import jax.numpy as jnp
    import numpy as np

    src, src_seq = parse_rep(args.src)
    dst, dst_seq = parse_rep(args.dst)
    x, _ = src.read(args.values, f"--from {args.src}")
    with jax.enable_x64(True):
        xj = jnp.asarray(exact_rescale(src, x), dtype=jnp.float64)
        if src.check is not None:
            xj = src.check(xj, project=args.project, atol=args.atol)
        out = np.asarray(convert(src, src_seq, dst, dst_seq, xj, args.degrees), dtype=np.float64)
        if not np.all(np.isfinite(out)):
            raise InputError(no_result(src, args.src, dst, args.project, x, out))
        notes = []
        for side, rep, text, seq, values in (
            ("input", src, args.src, src_seq, x),
            ("output", dst, args.dst, dst_seq, out),
        ):
            if rep.notes is not None:
                notes += rep.notes(side, text, seq, values, args.degrees, args.precision)
    if args.json:
        print(
            json.dumps(
                {
                    "from": args.src,
                    "to": args.dst,
                    "degrees": args.degrees,
                    "result": out.tolist(),
                }
            )
        )
    else:
        print_text(out, matrix=len(dst.shape) == 2, precision=args.precision)
    for note in notes:
        # stderr: a pipe reading the numbers is not disturbed.
        print(f"jaxrot convert: note: {note}", file=sys.stderr)
    return 0


def _identify_inputs(args):
    """(matrix, angles) of `jaxrot identify`, each as (values, half units)."""
    matrix_rep, angles_rep = BY_NAME[MATRIX], BY_NAME["euler"]
    if args.matrix == ["-"] and args.angles == ["-"]:
        raise InputError('only one of --matrix/--angles can be `-`; use {"matrix", "angles"}')
    matrix = angles = None
    for flag in ("matrix", "angles"):
        tokens = getattr(args, flag)
        if tokens == ["-"]:
            data = read_json_stdin(f"--{flag}")
            if isinstance(data, dict):
                unknown = set(data) - {"matrix", "angles"}
                if unknown:
                    raise InputError(f"stdin JSON: unknown keys {sorted(unknown)}")
                if "matrix" in data:
                    matrix = matrix_rep.shaped(json_array(data["matrix"], "matrix"), "matrix")
                if "angles" in data:
                    angles = angles_rep.shaped(json_array(data["angles"], "angles"), "angles")
            else:
                rep = matrix_rep if flag == "matrix" else angles_rep
                value = rep.shaped(json_array(data, f"--{flag}"), f"--{flag}")
                matrix, angles = (value, angles) if flag == "matrix" else (matrix, value)
    if matrix is None:
        if args.matrix is None:
            raise InputError("--matrix is required (9 numbers row-major, or `-`)")
        matrix = matrix_rep.read(args.matrix, "--matrix", json_ok=False)
    if angles is None:
        if args.angles is None:
            raise InputError("--angles is required (3 numbers, or `-`)")
        angles = angles_rep.read(args.angles, "--angles", json_ok=False)
    return matrix, angles


def _cmd_identify(args) -> int:
    import jax
    import jax.numpy as jnp

    from ._detective import identify_euler_convention

    matrix, angles = _identify_inputs(args)
    with jax.enable_x64(True):
        result = identify_euler_convention(
            jnp.asarray(matrix[0]), jnp.asarray(angles[0]), degrees=args.degrees, atol=args.atol
        )
    rounding = rounding_note(result, matrix[1], angles[1], args.degrees)
    if args.json:
        d = result.to_dict()
        d["rounding"] = None if rounding is None else {"note": rounding[0], "atol": rounding[1]}
        if args.all:
            d["candidates"] = [
                {k: getattr(c, k) for k in c.__dataclass_fields__} for c in result.candidates
            ]
        print(json.dumps(d))
    elif args.all:
        print(result.summary())
        if rounding is not None:
            print(rounding[0])
        for i, c in enumerate(result.candidates):
            mark = "*" if c in result.matches else " "
            print(f"{mark}{i + 1:3d}  {c.error:.2e}  {c.name}  {c.product}  {c.call}")
    else:
        notes = () if rounding is None else (rounding[0],)
        print("\n".join(result._table_lines(notes, warn_rotation=rounding is None)))
    return 0 if result.matches else 1


# --------------------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------------------


def _build_parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    parser = _Parser(
        prog="jaxrot",
        description="jaxrot: differentiable 3D rotations for JAX.\n"
        "Convert rotations between representations and identify Euler conventions.",
        epilog=_EPILOG_MAIN,
        formatter_class=fmt,
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"jaxrot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser(
        "convert",
        help="convert a rotation from one representation to another",
        description="Convert rotations from one representation to another (float64).",
        epilog=_EPILOG_CONVERT,
        formatter_class=fmt,
    )
    p.add_argument("--from", dest="src", required=True, metavar="REP", help="input representation")
    p.add_argument("--to", dest="dst", required=True, metavar="REP", help="output representation")
    p.add_argument("--degrees", action="store_true", help="angles in degrees (input and output)")
    p.add_argument("--json", action="store_true", help="print JSON instead of plain numbers")
    p.add_argument(
        "--precision",
        type=precision,
        default=12,
        metavar="N",
        help="significant digits of the text output, 1 to 17 (default 12; |x| < 1e-14 prints as 0)",
    )
    p.add_argument(
        "--project",
        action="store_true",
        help="project an input matrix to the nearest rotation instead of rejecting it",
    )
    p.add_argument(
        "--atol",
        type=tolerance,
        default=_MATRIX_ATOL,
        metavar="TOL",
        help=f"tolerance of the rotation-matrix check of the input (default {_MATRIX_ATOL:g})",
    )
    p.add_argument("values", nargs="*", metavar="NUMBER", help="the numbers, or `-` for JSON")
    p.set_defaults(func=_cmd_convert)

    p = sub.add_parser(
        "identify",
        help="find the Euler conventions that turn the angles into the matrix",
        description="Find every Euler convention that turns ANGLES into MATRIX "
        "(jaxrot.identify_euler_convention).",
        epilog=_EPILOG_IDENTIFY,
        formatter_class=fmt,
    )
    p.add_argument("--matrix", nargs="+", metavar="R", help="9 numbers row-major, or `-`")
    p.add_argument("--angles", nargs="+", metavar="A", help="3 numbers, or `-`")
    p.add_argument("--degrees", action="store_true", help="the angles are in degrees")
    p.add_argument(
        "--atol",
        type=tolerance,
        default=None,
        metavar="TOL",
        help="max entry error of a match (default 1.5e-8; for a rounded matrix the output "
        "says which --atol its printed digits need)",
    )
    p.add_argument("--all", action="store_true", help="list all 96 candidates")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_identify)
    return parser


def _protect_negative_numbers(argv: list[str]) -> list[str]:
    # A leading space makes argparse take the token as a value; float() ignores it.
    return [" " + a if NEGATIVE_NUMBER.match(a) else a for a in argv]


def _one_line(message: object) -> str:
    return " ".join(str(message).split())


def main(argv: list[str] | None = None) -> int:
    """Run the `jaxrot` command line and return its exit status.

    `jaxrot convert --from REP --to REP [--degrees] [--json] NUMBERS...` converts between
    `quat` (w x y z), `quat-xyzw`, `matrix` (9 numbers, row-major), `rotvec`,
    `axis-angle` (x y z angle) and `euler:SEQ` (SciPy's sequences); `jaxrot identify
    --matrix '...' --angles '...'` runs
    [`identify_euler_convention`][jaxrot.identify_euler_convention]. Exit status:
    0 on success, 1 when `identify` finds no convention, 2 for bad input (with a
    one-line message on stderr), 3 for an internal error.

    **Arguments:**

    - `argv`: the arguments without the program name, a list of strings; default
      `sys.argv[1:]`. Only with the default (a real command-line run) does it switch
      JAX to the CPU, unless `JAX_PLATFORMS` says otherwise.

    **Returns:**

    The exit status, an `int`.
    """
    if argv is None:
        argv = sys.argv[1:]
        if not os.environ.get("JAX_PLATFORMS"):
            # Three numbers are not worth starting an accelerator for.
            import jax

            jax.config.update("jax_platforms", "cpu")
    argv = list(argv)
    parser = _build_parser()
    try:
        args = parser.parse_args(_protect_negative_numbers(argv))
    except _UsageError as err:
        print(_one_line(err), file=sys.stderr)
        return 2
    except SystemExit as err:  # --help, --version
        return err.code if isinstance(err.code, int) else 0
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    prog = f"jaxrot {args.command}"
    try:
        return args.func(args)
    except (InputError, ValueError, TypeError) as err:
        # ValueError/TypeError: jaxrot's own input validation (shapes, sequences).
        if os.environ.get("JAXROT_DEBUG"):
            raise
        print(f"{prog}: error: {_one_line(err)}", file=sys.stderr)
        return 2
    except Exception as err:  # never a traceback for users
        if os.environ.get("JAXROT_DEBUG"):
            raise
        print(
            f"{prog}: internal error: {type(err).__name__}: {_one_line(err)} "
            "(set JAXROT_DEBUG=1 for a traceback and please report it)",
            file=sys.stderr,
        )
        return 3
