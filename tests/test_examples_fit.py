"""Run examples/fit_rotation.py (the README's main example) end to end."""

import os
import pathlib
import subprocess
import sys

EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "examples" / "fit_rotation.py"


def test_fit_rotation_example_runs(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg", JAX_PLATFORMS="cpu")
    env.pop("JAXROT_EXAMPLE_OUT", None)
    env.pop("JAX_NUMPY_RANK_PROMOTION", None)  # the users' default, not the suite's rule
    out_dir = tmp_path / "figures"
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--out", str(out_dir), "--batch", "200"],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    stdout = proc.stdout
    for row in ("umeyama (closed form)", "fit_rotation, L2", "fit_rotation, Cauchy", "vmap:"):
        assert row in stdout, stdout
    figure = out_dir / "fit_rotation.png"
    assert f"figure saved to {figure}" in stdout
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (tmp_path / "out").exists()  # --out was honoured

    # the robust fit beats the closed form on this outlier-ridden scene
    errors = {}
    for line in stdout.splitlines():
        for name in ("umeyama (closed form)", "fit_rotation, Cauchy"):
            if line.startswith(name):
                errors[name] = float(line[len(name) :].split()[0])
    assert errors["fit_rotation, Cauchy"] < 0.2 * errors["umeyama (closed form)"], stdout
