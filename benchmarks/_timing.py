"""Timing: the median of repeated runs, and ratios of two sides timed alternately."""

from __future__ import annotations

import statistics
import subprocess
import time

# `--clock cpu` times with the process's CPU time (all threads) instead of wall time: less
# sensitive to other processes on a shared machine, for before/after comparisons only.
CLOCK = {"fn": time.perf_counter}


def use_cpu_clock(on: bool) -> None:
    CLOCK["fn"] = time.process_time if on else time.perf_counter


def block(x):
    import jax

    return jax.block_until_ready(x)


def _inner_count(fn, args, min_time, tries=1):
    """Back-to-back calls per timed run, so that a run lasts about `min_time` seconds; from
    the fastest of `tries` calls, so that one call slowed by another process does not leave
    every run a single call."""
    once = float("inf")
    for _ in range(tries):
        t0 = time.perf_counter()
        block(fn(*args))
        once = min(once, time.perf_counter() - t0)
    return int(min(max(1, min_time / max(once, 1e-7)), 10_000))


def _run(fn, args, inner):
    clock = CLOCK["fn"]
    t0 = clock()
    for _ in range(inner):
        block(fn(*args))
    return (clock() - t0) / inner


def timeit(fn, args, repeats, min_time):
    """Median over `repeats` runs of the mean time per call, after one warm-up call."""
    block(fn(*args))
    inner = _inner_count(fn, args, min_time)
    return statistics.median(_run(fn, args, inner) for _ in range(repeats))


def spread(ratios):
    """Median, min and max of a list of ratios."""
    return {"median": statistics.median(ratios), "min": min(ratios), "max": max(ratios)}


def alternate(fn_a, args_a, fn_b, args_b, repeats, min_time):
    """Time `fn_a` and `fn_b` in turns (A B, B A, A B, ...) and return both medians and the
    ratios a/b of each pair, so that a slow phase of a shared machine falls on both sides.

    Each side gets one warm-up call and the same number of back-to-back calls per run
    (fixed from the fastest of five calls of the faster side), so the two means cover
    comparable spans.
    """
    block(fn_a(*args_a))
    block(fn_b(*args_b))
    inner = max(_inner_count(f, x, min_time, tries=5) for f, x in ((fn_a, args_a), (fn_b, args_b)))
    ta, tb = [], []
    for i in range(repeats):
        if i % 2 == 0:
            ta.append(_run(fn_a, args_a, inner))
            tb.append(_run(fn_b, args_b, inner))
        else:
            tb.append(_run(fn_b, args_b, inner))
            ta.append(_run(fn_a, args_a, inner))
    return {
        "a": statistics.median(ta),
        "b": statistics.median(tb),
        "ratio": spread([x / y for x, y in zip(ta, tb, strict=True)]),
    }


def alternate_commands(cmd_a, cmd_b, repeats, env=None):
    """Wall time of two commands run in turns, `repeats` times each, after one untimed run
    of each (which writes the bytecode caches); ratios a/b of each pair, as `alternate`."""

    def once(cmd):
        t0 = time.perf_counter()
        subprocess.run(cmd, env=env, check=True, capture_output=True)
        return time.perf_counter() - t0

    once(cmd_a)
    once(cmd_b)
    ta, tb = [], []
    for i in range(repeats):
        if i % 2 == 0:
            ta.append(once(cmd_a))
            tb.append(once(cmd_b))
        else:
            tb.append(once(cmd_b))
            ta.append(once(cmd_a))
    return {
        "a": statistics.median(ta),
        "b": statistics.median(tb),
        "ratio": spread([x / y for x, y in zip(ta, tb, strict=True)]),
    }


def first_call(make, args):
    """Wall time of the first call of a freshly jitted function (trace+compile+run)."""
    f = make()
    t0 = time.perf_counter()
    block(f(*args))
    return time.perf_counter() - t0


def safe(fn, *a, **k):
    """Run a benchmark, turning an exception from a peer into `None` (printed n/a)."""
    try:
        return fn(*a, **k)
    except Exception as e:  # noqa: BLE001 - a broken peer must not stop the run
        print(f"    ({type(e).__name__}: {str(e).splitlines()[0][:120] if str(e) else ''})")
        return None
