"""The lane of the tests that need XLA:CPU exactly as users get it (conftest.py's
`PIPELINE_FILES`): the ulp bounds of the polynomial `sincos`/`atan2` and the series
helpers against mpmath (test_numerics.py), the exact results under scaling by powers of two
(test_scale_invariance.py), and the optimised programs of `jax.vmap` against the batched
call (test_vmap_programs.py). The rest of the suite compiles with XLA's backend
optimisations off (see conftest.py); these run in one pytest subprocess with the compiler
options the suite was started with, on one core.
"""

import os
import pathlib
import re
import subprocess
import sys

from .conftest import PIPELINE_FILES

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_default_pipeline_lane():
    env = dict(os.environ, JAXROT_TEST_LANE="default-pipeline")
    user_flags = env.pop("JAXROT_TEST_USER_XLA_FLAGS", "")
    if user_flags:
        env["XLA_FLAGS"] = user_flags
    else:
        env.pop("XLA_FLAGS", None)
    files = [str(ROOT / "tests" / name) for name in PIPELINE_FILES]
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", *files, "-n", "0", "-p", "no:cacheprovider", "-v"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-3000:]
    # the lane collected and passed tests of every one of its files
    summary = [line for line in proc.stdout.splitlines() if re.search(r"\d+ passed", line)]
    assert summary and "skipped" not in summary[-1], proc.stdout[-3000:]
    for name in PIPELINE_FILES:
        assert name in proc.stdout, f"{name} did not run in the lane"
