"""bench/mutations.py must keep applying to the code: a mutant whose text no longer exists would
silently stop being checked."""

import subprocess
import sys

from tests.conftest import REPO


def test_every_listed_mutant_still_applies_to_the_current_code():
    r = subprocess.run([sys.executable, "bench/mutations.py", "--check"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "mutants apply cleanly" in r.stdout
