"""Run examples/gimbal_lock.py in a subprocess, with the plot sent to a temporary folder."""

import os
import re
import subprocess
import sys
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "gimbal_lock.py"


def test_gimbal_lock_example(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("JAX_NUMPY_RANK_PROMOTION", None)  # the users' default, not the suite's rule
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--out", str(tmp_path), "--points", "41"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout
    png = tmp_path / "gimbal_lock.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"Plot saved to {png}" in out
    # Each table: the row at the exact lock (offset +0.00e+00) has rank 2 for the Euler
    # rate matrices and 3 for the quaternion and rotation-vector ones; all others 3.
    tables = re.split(r"\n(?=\S)", out.split("\n\n", 1)[1])
    seen = set()
    for table in tables:
        title = table.splitlines()[0].strip()
        if not (title.startswith("euler") or "sweep" in title):
            continue
        rows = [r.split() for r in table.splitlines()[2:] if r.strip()]
        ranks = {r[0]: int(r[-1]) for r in rows}
        assert len(ranks) == 11, table
        at_lock = ranks.pop("+0.00e+00")
        assert at_lock == (2 if title.startswith("euler") else 3), title
        assert set(ranks.values()) == {3}, title
        seen.add(title)
    assert {"euler xyz", "euler zxz"} <= seen and len(seen) == 6, seen
