"""Smoke test: `benchmarks/run.py --quick` runs and writes its JSON, Markdown and plot;
the HLO helpers count kernels and compare modules."""

import json
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_benchmark_quick(tmp_path):
    out = tmp_path / "results.json"
    md = tmp_path / "table.md"
    png = tmp_path / "plot.png"
    cmd = [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick"]
    cmd += ["--json", str(out), "--markdown", str(md), "--plot", str(png)]
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    res = json.loads(out.read_text())
    assert {r["op"] for r in res["rows"]} == {"quat_to_matrix", "quat_slerp"}
    for r in res["rows"]:
        assert r["times"]["jaxrot"] > 0 and r["times"]["stream"] > 0
        assert r["vs_stream"] > 0 and r["grad_over_fwd"] > 0
        assert r["compile"] is not None
    assert "kabsch" in res["fitting"] and "vmap_kabsch" in res["fitting"]
    # The vmap rows: one per op and size, both sides timed, the same results.
    assert [(r["op"], r["n"]) for r in res["vmap"]] == [
        ("quat_to_matrix", 1000),
        ("quat_slerp", 1000),
    ]
    for r in res["vmap"]:
        assert r["vmap"] > 0 and r["batched"] > 0
        assert 0 < r["ratio"]["min"] <= r["ratio"]["median"] <= r["ratio"]["max"]
        assert min(r["kernels"]) >= 1 and r["max_abs_diff"] < 1e-5
    text = md.read_text()
    assert "| `quat_to_matrix` |" in text and "| `quat_slerp` | 1,000 |" in text
    assert png.stat().st_size > 1000


def _benchmarks_module(name):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        return __import__(name)
    finally:
        sys.path.pop(0)


def test_hlo_profile_counts_kernels_and_bytes():
    prof = _benchmarks_module("_hlo").hlo_profile(["quat_multiply", "matrix_to_quat"], 1000)["ops"]
    qm = prof["quat_multiply"]
    # Two (1000, 4) float32 inputs; the forward writes at least its (1000, 4) output.
    assert qm["input_mb"] == 2 * 1000 * 4 * 4 / 1e6
    assert qm["forward"]["kernels"] >= 1 and qm["forward"]["mb_written"] >= 0.016
    # The gradient writes at least both input gradients.
    assert qm["grad"]["mb_written"] >= 0.032
    assert prof["matrix_to_quat"]["grad"]["kernels"] > prof["matrix_to_quat"]["forward"]["kernels"]


def test_hlo_compare_ignores_names_only():
    import jax.numpy as jnp

    hlo = _benchmarks_module("_hlo")
    x = (jnp.ones((100, 4), jnp.float32),)
    # The same computation under other argument names compiles to the same module...
    same = hlo.compare(lambda q: jnp.sin(q) * 2, lambda a: jnp.sin(a) * 2, x)
    assert same["same_hlo"] and same["kernels"][0] == same["kernels"][1]
    # ... and a different one does not.
    assert not hlo.compare(lambda q: jnp.sin(q) * 2, lambda q: jnp.cos(q) * 2, x)["same_hlo"]


def test_update_results_replaces_only_the_sections_that_ran(tmp_path):
    report = _benchmarks_module("_report")
    page = tmp_path / "RESULTS.md"
    page.write_text(
        "a\n<!-- tables: start -->\nold\n<!-- tables: end -->\nb\n"
        "<!-- vmap: start -->\nold\n<!-- vmap: end -->\nc\n"
    )
    report.update_results(page, {"vmap": "new"})
    assert page.read_text() == (
        "a\n<!-- tables: start -->\nold\n<!-- tables: end -->\nb\n"
        "<!-- vmap: start -->\nnew\n<!-- vmap: end -->\nc\n"
    )
