"""examples/fig2_and_focus_cue.py runs and prints the paper's numbers (matplotlib is a test-only dependency)."""

import subprocess
import sys

from conftest import REPO

import metaii


def test_the_example_reproduces_fig2h_and_the_focus_cue_numbers(tmp_path):
    pytest_mpl = __import__("pytest").importorskip("matplotlib")
    assert pytest_mpl
    p = subprocess.run([sys.executable, str(REPO / "examples" / "fig2_and_focus_cue.py"), str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "fig2h_mtf.png").stat().st_size > 10_000
    lines = p.stdout.splitlines()
    cue = metaii.focus_cue("real")
    assert lines[0].startswith("focal length 5.7") and len(lines) == 2 + len(cue.cases)
    assert lines[-1] == f"parallax: predicted {cue.parallax_predicted_rad * 1e3:.3f} mrad, simulated {cue.parallax_simulated_rad * 1e3:.3f} mrad"
