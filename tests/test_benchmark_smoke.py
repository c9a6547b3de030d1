"""Smoke test: `benchmarks/run.py --quick` runs and writes its JSON, Markdown and plot."""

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
    assert "| `quat_to_matrix` |" in md.read_text()
    assert png.stat().st_size > 1000


def test_hlo_profile_counts_kernels_and_bytes():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import run
    finally:
        sys.path.pop(0)
    prof = run.hlo_profile(["quat_multiply", "matrix_to_quat"], 1000)["ops"]
    qm = prof["quat_multiply"]
    # Two (1000, 4) float32 inputs; the forward writes at least its (1000, 4) output.
    assert qm["input_mb"] == 2 * 1000 * 4 * 4 / 1e6
    assert qm["forward"]["kernels"] >= 1 and qm["forward"]["mb_written"] >= 0.016
    # The gradient writes at least both input gradients.
    assert qm["grad"]["mb_written"] >= 0.032
    assert prof["matrix_to_quat"]["grad"]["kernels"] > prof["matrix_to_quat"]["forward"]["kernels"]
