"""The learning parts stay out of the way: the command line and the method registry load
neither torch nor the RL libraries until an RL env or the rl-policy method is built."""

from __future__ import annotations

import subprocess
import sys


def test_cli_and_registry_import_no_learning_libraries():
    code = (
        "import sys\n"
        "import searchtrack.cli, searchtrack.envs\n"
        "from searchtrack.methods.base import method_names\n"
        "assert 'rl-policy' in method_names()\n"
        "print(sorted(m for m in ('torch', 'pettingzoo', 'gymnasium') if m in sys.modules))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert done.stdout.strip() == "[]"
