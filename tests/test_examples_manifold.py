"""Run examples/pose_graph.py and examples/optax_cameras.py end to end, and check the
errors they print against the truth."""

import os
import pathlib
import subprocess
import sys

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


def _run(script, *args, cwd):
    env = dict(os.environ, MPLBACKEND="Agg", JAX_PLATFORMS="cpu")
    env.pop("JAXROT_EXAMPLE_OUT", None)
    env.pop("JAX_NUMPY_RANK_PROMOTION", None)  # the users' default, not the suite's rule
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=cwd,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def _row(stdout, name):
    """The numbers after `name` on the line that starts with it."""
    line = next(x for x in stdout.splitlines() if x.startswith(name))
    return [float(v) for v in line[len(name) :].split()]


def test_pose_graph_example_runs(tmp_path):
    out_dir = tmp_path / "figures"
    stdout = _run("pose_graph.py", "--out", str(out_dir), cwd=tmp_path)
    figure = out_dir / "pose_graph.png"
    assert f"figure saved to {figure}" in stdout
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (tmp_path / "out").exists()  # --out was honoured

    # rows: rotation error mean, max (deg); position error mean, max (m)
    odometry = _row(stdout, "chained odometry")
    l2 = _row(stdout, "synchronize_poses, L2")
    cauchy = _row(stdout, "synchronize_poses, Cauchy")
    oracle = _row(stdout, "(oracle: L2, inliers only)")
    assert cauchy[0] < 2.0 and cauchy[1] < 5.0, stdout  # 1 deg of noise per edge
    assert cauchy[2] < 0.3 and cauchy[3] < 1.0, stdout
    # the outliers pull the L2 solution far off; the robust one is near the oracle's
    assert l2[0] > 5 * cauchy[0] and l2[2] > 5 * cauchy[2], stdout
    assert odometry[0] > 3 * cauchy[0], stdout  # the chained odometry drifts
    assert cauchy[0] < 1.5 * oracle[0] and cauchy[2] < 1.5 * oracle[2], stdout
    # the residuals flag the wrong loop closures, and little else
    line = next(x for x in stdout.splitlines() if x.startswith("edges with a rotation residual"))
    flagged = int(line.split(":")[1].split(",")[0])
    caught, _, n_bad = line.rsplit(":", 1)[1].split()  # "114 of 114"
    caught, n_bad = int(caught), int(n_bad)
    assert n_bad > 50 and caught >= 0.9 * n_bad and flagged <= caught + 0.05 * n_bad, line


def test_optax_cameras_example_runs(tmp_path):
    stdout = _run("optax_cameras.py", cwd=tmp_path)
    lines = stdout.splitlines()
    header = next(i for i, x in enumerate(lines) if x.lstrip().startswith("camera"))
    rows = [[float(v) for v in x.split()] for x in lines[header + 2 : header + 10]]
    assert [int(r[0]) for r in rows] == list(range(8)), stdout
    start, adam, ls = (max(r[k] for r in rows) for k in (1, 2, 3))
    assert start > 60, stdout  # the identity start is far off
    assert adam < 0.5 and ls < 0.5, stdout  # 0.2 deg of noise on 40 directions per camera
    assert "least_squares: successful" in stdout
    gap = float(next(x for x in lines if x.startswith("adam vs least_squares")).split()[-2])
    assert gap < 1e-3, stdout  # the two optimisers reach the same minimum (docs: a thousandth)
    on_group = float(next(x for x in lines if x.startswith("adam's result")).split()[-1])
    assert on_group < 1e-12, stdout
