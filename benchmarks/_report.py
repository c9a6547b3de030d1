"""The report: the machine, the Markdown tables, the plot, the targets, and the update of
the tables of benchmarks/RESULTS.md between their markers."""

from __future__ import annotations

import datetime
import os
import platform

import numpy as np
from _cases import PEERS

VMAP_TARGET = 1.3


def fmt_t(t):
    if t is None:
        return "n/a"
    if t < 1e-3:
        return f"{t * 1e6:.0f} µs" if t >= 1e-5 else f"{t * 1e6:.1f} µs"
    if t < 1:
        return f"{t * 1e3:.2f} ms" if t < 1e-2 else f"{t * 1e3:.1f} ms"
    return f"{t:.2f} s"


def fmt_r(r):
    return "n/a" if r is None else f"{r:.2f}"


COLUMNS = ("jaxrot", "stream") + PEERS


def machine_info():
    import jax

    info = {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu_name(),
        "cores": os.cpu_count(),
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "numpy": np.__version__,
    }
    for mod in ("jaxlib", "scipy", "jaxlie", "jaxrot"):
        info[mod] = _version(mod)
    return info


def _version(mod):
    try:
        from importlib.metadata import version

        return version(mod)
    except Exception:  # noqa: BLE001
        return "not installed"


def _cpu_name():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _measured(result):
    info = result["machine"]
    return (
        f"Measured {info['date']} on {info['cpu']} ({info['cores']} cores), "
        f"{info['platform']}; Python {info['python']}, jax {info['jax']} "
        f"(jaxlib {info['jaxlib']}, backend {info['backend']}), numpy {info['numpy']}, "
        f"scipy {info['scipy']}, jaxlie {info['jaxlie']}, jaxrot {info['jaxrot']}. "
        f"Load average {result['load_before']:.2f} before, {result['load_after']:.2f} after "
        f"the run. Allocator: {result.get('malloc', 'default')}."
    )


def markdown_sections(result):
    """The Markdown of each part that was run, by the name of its markers in RESULTS.md:
    "tables" (the op table, fitting, primitives, HLO), "vmap" and "startup"."""
    out = {}
    if result.get("rows"):
        out["tables"] = markdown_tables(result)
    if result.get("vmap"):
        out["vmap"] = markdown_vmap(result)
    if result.get("startup"):
        out["startup"] = markdown_startup(result)
    if result.get("eager"):
        out["eager"] = markdown_eager(result)
    return out


def markdown(result):
    """Every part that was run, one after the other (benchmarks/table.md)."""
    return "\n".join(markdown_sections(result).values())


def _spread(r):
    return f"{r['median']:.2f} ({r['min']:.2f}-{r['max']:.2f})"


def markdown_vmap(result):
    rows = result["vmap"]
    lines = [
        _measured(result) + f" float32; {result['repeats']} timed runs of each side, in "
        "turns (A B, B A, ...); each run the mean of back-to-back calls lasting at least "
        f"{result['min_time']} s. Ratio: median (min-max) over the pairs of runs.",
        "",
        "| op | N | vmap | batched | vmap / batched | kernels (vmap, batched) "
        "| transposes (vmap, batched) | same HLO |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| `{r['op']}` | {r['n']:,} | {fmt_t(r['vmap'])} | {fmt_t(r['batched'])} | "
            f"{_spread(r['ratio'])} | {r['kernels'][0]}, {r['kernels'][1]} | "
            f"{r['transposes'][0]}, {r['transposes'][1]} | "
            f"{'yes' if r['same_hlo'] else 'no'} |"
        )
    lines.append("")
    return "\n".join(lines)


def markdown_startup(result):
    st = result["startup"]
    lines = [
        _measured(result) + f" Wall time of each command, {st['repeats']} runs of each "
        "side in turns after one untimed run of each; ratio: median (min-max) over the "
        "pairs.",
        "",
        '| command | time | `python -c "import jax"` | ratio |',
        "|---|---:|---:|---:|",
    ]
    for name, r in st["rows"].items():
        cmd = 'python -c "import jaxrot"' if name == "import jaxrot" else "python -m jaxrot --help"
        lines.append(
            f"| `{cmd}` | {r['time']:.2f} s | {r['import_jax']:.2f} s | {_spread(r['ratio'])} |"
        )
    lines.append("")
    return "\n".join(lines)


def markdown_eager(result):
    e = result["eager"]
    opts = ", ".join(f"{k}={v!r}" for k, v in e["options"].items())
    lines = [
        _measured(result) + f" `fit_rotation(src, dst, {opts})`, float32, N = {e['n']:,}; "
        f"{result['repeats']} timed runs of each side in turns after the first call of "
        "each; ratio eager / jit: median (min-max) over the pairs. First call: trace, "
        "compile and run of a fresh `jax.jit`, on empty caches.",
        "",
        "| call | eager | `jax.jit` | eager / jit | first jitted call | HLO instructions |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, r in e["rows"].items():
        label = "fit_rotation" if name == "forward" else "jax.grad of fit_rotation"
        lines.append(
            f"| `{label}` | {fmt_t(r['eager'])} | {fmt_t(r['jit'])} | {_spread(r['ratio'])} "
            f"| {e[f'first_call_{name}']:.2f} s | {e[f'hlo_{name}']:,} |"
        )
    lines.append("")
    return "\n".join(lines)


def markdown_tables(result):
    lines = [
        _measured(result) + f" Median of {result['repeats']} runs, float32, time per call "
        "for the whole batch.",
        "",
    ]
    rows = result["rows"]
    sizes = sorted({r["n"] for r in rows})
    for n in sizes:
        lines += [
            f"**N = {n:,}**",
            "",
            "| op | jaxrot | stream | jaxlie | jax.scipy | scipy | scipy-jax "
            "| jaxrot/stream | jaxrot/peer | grad/fwd | compile |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for r in rows:
            if r["n"] != n:
                continue
            t = r["times"]
            cells = [f"`{r['op']}`"] + [fmt_t(t.get(c)) for c in COLUMNS]
            cells += [fmt_r(r["vs_stream"]), _peer_cell(r), fmt_r(r["grad_over_fwd"])]
            cells.append("" if r["compile"] is None else f"{r['compile']:.3f} s")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    fit = result.get("fitting", {})
    if fit:
        lines += ["**Fitting** (float32; SciPy in float64 NumPy)", ""]
        lines += ["| case | jaxrot | SciPy | speed-up | steps | max error | compile |"]
        lines += ["|---|---:|---:|---:|---:|---:|---:|"]
        k = fit.get("kabsch")
        if k:
            lines.append(
                f"| `kabsch`, N = {k['N']:,} | {fmt_t(k['jaxrot'])} | "
                f"{fmt_t(k.get('scipy'))} (`align_vectors`) | "
                f"{fmt_r(_div(k.get('scipy'), k['jaxrot']))}× | | {k['error']:.1e} rad | "
                f"{k['compile']:.3f} s |"
            )
        k = fit.get("vmap_kabsch")
        if k:
            lines.append(
                f"| `vmap(kabsch)`, {k['batch']:,} × {k['N']} | {fmt_t(k['jaxrot'])} | "
                f"{fmt_t(k.get('scipy_loop'))} (loop) | "
                f"{fmt_r(_div(k.get('scipy_loop'), k['jaxrot']))}× | | {k['error']:.1e} rad | |"
            )
        for loss in ("l2", "cauchy"):
            k = fit.get(f"fit_rotation[{loss}]")
            if k:
                what = f", {int(k['outliers'] * 100)}% outliers" if k["outliers"] else ""
                lines.append(
                    f"| `fit_rotation` {loss}, N = {k['N']:,}{what} | {fmt_t(k['time'])} | | "
                    f"| {k['steps']} | {k['error']:.1e} rad | {k['compile']:.2f} s |"
                )
        lines.append("")
    prim = result.get("primitives")
    if prim:
        lines += [
            f"**XLA:CPU primitives** (float32, jitted, N = {prim['n']:,} elements)",
            "",
            "| primitive | ns per element |",
            "|---|---:|",
        ]
        for name, t in prim["seconds_per_element"].items():
            lines.append(f"| {name} | {t * 1e9:.2f} |")
        lines.append("")
    hlo = result.get("hlo")
    if hlo:
        lines += [
            f"**What XLA:CPU made of each op** (optimised HLO, N = {hlo['n']:,}): kernels "
            "(fusions and other ops of the entry computation) and the bytes their outputs "
            "write, for the forward and for `value_and_grad` of the sum",
            "",
            "| op | input MB | forward kernels | forward MB written | grad kernels | "
            "grad MB written |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for op, row in hlo["ops"].items():
            f, g = row["forward"], row["grad"]
            lines.append(
                f"| `{op}` | {row['input_mb']:.0f} | {f['kernels']} | {f['mb_written']:.0f} | "
                f"{g['kernels']} | {g['mb_written']:.0f} |"
            )
        lines.append("")
    return "\n".join(lines)


def _div(a, b):
    return None if a is None or b is None else a / b


def _peer_cell(r):
    if r["vs_best_peer"] is None:
        return "n/a"
    return f"{r['vs_best_peer']:.2f} ({r['best_peer']})"


def plot(result, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    sizes = sorted({r["n"] for r in rows})
    fig, axes = plt.subplots(1, len(sizes), figsize=(6.5 * len(sizes), 6.5), squeeze=False)
    colors = dict(zip(COLUMNS, plt.rcParams["axes.prop_cycle"].by_key()["color"], strict=False))
    for ax, n in zip(axes[0], sizes, strict=True):
        rs = [r for r in rows if r["n"] == n]
        height = 0.8 / len(COLUMNS)
        for j, col in enumerate(COLUMNS):
            ys, xs = [], []
            for i, r in enumerate(rs):
                t = r["times"].get(col)
                if t is not None:
                    ys.append(i + (j - len(COLUMNS) / 2 + 0.5) * height)
                    xs.append(t * 1e3)
            ax.barh(ys, xs, height=height, label=col, color=colors.get(col))
        ax.set_yticks(range(len(rs)))
        ax.set_yticklabels([r["op"] for r in rs], fontsize=8)
        ax.invert_yaxis()
        ax.set_xscale("log")
        ax.set_xlabel("time per batch [ms] (log scale)")
        ax.set_title(f"N = {n:,} (float32, CPU)")
        ax.grid(axis="x", alpha=0.3)
    axes[0][0].legend(fontsize=8, loc="lower right")
    fig.suptitle(f"jaxrot benchmarks, {result['machine']['cpu']}, {result['machine']['date']}")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def print_table(result):
    rows = result["rows"]
    if not rows:
        return
    head = f"{'op':22s} {'N':>8s} " + " ".join(f"{c:>10s}" for c in COLUMNS)
    head += f" {'/stream':>8s} {'/peer':>8s} {'grad/fwd':>8s} {'compile':>8s}"
    print(head)
    print("-" * len(head))
    for r in rows:
        t = r["times"]
        line = f"{r['op']:22s} {r['n']:>8d} "
        line += " ".join(f"{fmt_t(t.get(c)):>10s}" for c in COLUMNS)
        line += f" {fmt_r(r['vs_stream']):>8s} {fmt_r(r['vs_best_peer']):>8s}"
        line += f" {fmt_r(r['grad_over_fwd']):>8s}"
        line += f" {'' if r['compile'] is None else format(r['compile'], '.3f'):>8s}"
        print(line)


def targets(result):
    """The issue's targets, checked on the measured ratios."""
    rows = result["rows"]
    big = max((r["n"] for r in rows), default=None)
    missed = []
    for r in rows:
        if r["n"] == big and r["vs_stream"] is not None and r["vs_stream"] > 1.5:
            missed.append(f"{r['op']}: {r['vs_stream']:.2f}x the streaming baseline (> 1.5)")
        if r["vs_best_peer"] is not None and r["vs_best_peer"] >= 1.0:
            missed.append(
                f"{r['op']} N={r['n']}: {r['vs_best_peer']:.2f}x {r['best_peer']} (not faster)"
            )
        if r["grad_over_fwd"] is not None and r["grad_over_fwd"] > 3.0:
            missed.append(f"{r['op']} N={r['n']}: gradient {r['grad_over_fwd']:.2f}x forward (> 3)")
        if r["compile"] is not None and r["compile"] > 0.3:
            missed.append(f"{r['op']}: compile {r['compile']:.3f} s (> 0.3)")
    k = result.get("fitting", {}).get("vmap_kabsch")
    if k and k.get("scipy_loop"):
        s = k["scipy_loop"] / k["jaxrot"]
        if s < 20:
            missed.append(f"vmap(kabsch): {s:.1f}x the SciPy loop (< 20)")
    e = result.get("eager")
    for name, r in (e or {}).get("rows", {}).items():
        if r["ratio"]["median"] > 3.0:
            missed.append(f"eager fit_rotation {name}: {_spread(r['ratio'])}x jit (> 3)")
    if e and e["first_call_forward"] > 1.5:
        missed.append(f"fit_rotation first call {e['first_call_forward']:.2f} s (> 1.5)")
    if e and e["first_call_gradient"] > 3.0:
        missed.append(f"fit_rotation gradient first call {e['first_call_gradient']:.2f} s (> 3)")
    for r in result.get("vmap") or ():
        if r["ratio"]["median"] > VMAP_TARGET:
            missed.append(
                f"vmap({r['op']}) N={r['n']}: {_spread(r['ratio'])}x the batched call "
                f"(> {VMAP_TARGET})"
            )
    return missed


def update_results(path, sections):
    """Put each Markdown text of `sections` between the markers `<!-- NAME: start -->` and
    `<!-- NAME: end -->` of the file `path`."""
    with open(path) as f:
        text = f.read()
    for name, body in sections.items():
        start, end = f"<!-- {name}: start -->", f"<!-- {name}: end -->"
        head, sep, rest = text.partition(start)
        _, sep2, tail = rest.partition(end)
        if not sep or not sep2:
            raise SystemExit(f"{path}: no {start} ... {end} markers")
        text = head + start + "\n" + body + "\n" + end + tail
    with open(path, "w") as f:
        f.write(text)
