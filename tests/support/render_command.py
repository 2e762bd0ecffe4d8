"""``volray render`` from the checkout (``python -m tools.render_cli``, what ``./volray render`` runs) in a
subprocess, as a user runs it: the batch tests' one way to call the command."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def render_command(*args, timeout=240, check=None) -> subprocess.CompletedProcess:
    """Run the command with ``args`` (anything, as text) from the repository root; ``check``: the exit status it
    must end with (None: any), else the test fails with the end of its stderr."""
    result = subprocess.run([sys.executable, "-m", "tools.render_cli", *map(str, args)], cwd=ROOT,
                            capture_output=True, text=True, timeout=timeout, check=False)
    if check is not None:
        assert result.returncode == check, result.stderr[-3000:]
    return result
