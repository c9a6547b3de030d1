"""What XLA:CPU made of an op: kernels and bytes written, from the optimised HLO."""

from __future__ import annotations

import re

import numpy as np
from _cases import jaxrot_fn, make_inputs, to_device

_BYTES = {
    "f64": 8,
    "f32": 4,
    "f16": 2,
    "bf16": 2,
    "s64": 8,
    "s32": 4,
    "u32": 4,
    "s8": 1,
    "u8": 1,
    "pred": 1,
}
_SKIP = {
    "parameter",
    "constant",
    "get-tuple-element",
    "tuple",
    "bitcast",
    "copy-start",
    "copy-done",
}


def hlo_traffic(text):
    """(kernels, MB written) of the entry computation of an optimised HLO module: every
    instruction other than parameters, constants, tuples and bitcasts is a kernel whose
    outputs go to memory."""
    entry = text[text.index("ENTRY") :]
    kernels, written = 0, 0
    for line in entry.splitlines()[1:]:
        m = re.match(r"\s*(?:ROOT )?%\S+ = (.+?) ([\w-]+)\(", line)
        if not m or m.group(2) in _SKIP:
            continue
        kernels += 1
        for dt, dims in re.findall(
            r"\b(f64|f32|f16|bf16|s64|s32|u32|s8|u8|pred)\[([\d,]*)\]", m.group(1)
        ):
            size = int(np.prod([int(d) for d in dims.split(",") if d])) if dims else 1
            written += size * _BYTES[dt]
    return kernels, written / 1e6


def hlo_profile(ops, n):
    """What XLA:CPU made of each op at batch size n: kernels and bytes written by the
    forward and by value_and_grad of the sum (from the optimised HLO, no timing)."""
    import jax

    out = {}
    for op in ops:
        args = to_device(make_inputs(op, n)["wxyz"])
        f = jaxrot_fn(op)
        vg = jax.value_and_grad(lambda *a, f=f: f(*a).sum(), argnums=tuple(range(len(args))))
        row = {}
        for name, fn in (("forward", f), ("grad", vg)):
            kernels, mb = hlo_traffic(compiled_text(fn, args))
            row[name] = {"kernels": kernels, "mb_written": mb}
        row["input_mb"] = sum(a.size * a.dtype.itemsize for a in args) / 1e6
        out[op] = row
        print(
            f"  {op:22s} forward {row['forward']['kernels']:3d} kernels "
            f"{row['forward']['mb_written']:7.1f} MB, value_and_grad "
            f"{row['grad']['kernels']:3d} kernels {row['grad']['mb_written']:7.1f} MB",
            flush=True,
        )
    return {"n": n, "ops": out}


def compiled_text(fn, args):
    import jax

    return jax.jit(fn).lower(*args).compile().as_text()


def _body(text):
    """The computations of an optimised module without instruction names, metadata and
    the tables of source locations, so that two compilations of one computation compare
    equal."""
    lines = [x for x in text.splitlines() if re.match(r"\s*(ROOT )?%|ENTRY|\}", x)]
    text = re.sub(r", (metadata|stack_frame_id)=(\{[^}]*\}|\d+)", "", "\n".join(lines))
    # Parameter names in the signatures (they come from Python's argument names).
    text = re.sub(r"([(,] ?)[\w.]+: ", r"\1p: ", text)
    names = {}

    def rename(m):
        return names.setdefault(m.group(0), f"%v{len(names)}")

    return re.sub(r"%[\w.-]+", rename, text)


def compare(fn_a, fn_b, args):
    """Kernels, MB written and transposes (inside fusions too) of both sides, and whether
    their optimised HLO is the same up to instruction names."""
    ta, tb = compiled_text(fn_a, args), compiled_text(fn_b, args)
    (ka, ma), (kb, mb) = hlo_traffic(ta), hlo_traffic(tb)
    return {
        "kernels": [ka, kb],
        "mb_written": [ma, mb],
        "transposes": [len(re.findall(r" transpose\(", t)) for t in (ta, tb)],
        "same_hlo": _body(ta) == _body(tb),
    }
