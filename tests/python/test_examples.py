"""examples/python/quickstart.py runs (with or without matplotlib)."""

import subprocess
import sys

from conftest import REPO


def test_quickstart_runs_and_reproduces_the_torques(tmp_path):
    figure = tmp_path / "errors.png"
    done = subprocess.run(
        [sys.executable, str(REPO / "examples" / "python" / "quickstart.py"), str(figure)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "Run(samples=1001" in done.stdout
    assert "reproduces the run's torques: True" in done.stdout
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert "install matplotlib" in done.stdout
    else:
        assert figure.stat().st_size > 0
