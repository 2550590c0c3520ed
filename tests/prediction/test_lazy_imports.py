"""scikit-learn is imported only for the Gaussian-process predictors."""

from __future__ import annotations

import subprocess
import sys

from searchtrack.prediction.gaussian_process import KERNELS
from searchtrack.prediction.registry import GP_KERNELS, PREDICTORS


def run_python(code: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    return done.stdout.strip()


def test_registry_names_every_gp_kernel():
    assert GP_KERNELS == tuple(KERNELS)
    assert {f"gp-{k}" for k in KERNELS} <= set(PREDICTORS)


def test_missions_without_a_gp_never_import_sklearn():
    out = run_python(
        "import sys\n"
        "from searchtrack import Scenario\n"
        "from searchtrack.sim.engine import Mission\n"
        "from searchtrack.prediction import load_predictor\n"
        "for method in ('nearest-frontier', 'ours'):\n"
        "    sc = Scenario.build({'map': {'env': 'open'}, 'agents': {'count': 2},\n"
        "                         'targets': {'count': 2}, 'method': {'name': method}})\n"
        "    Mission(sc)\n"
        "load_predictor('cv'), load_predictor('lstm')\n"
        "print('sklearn' in sys.modules, 'torch' in sys.modules)\n"
        "from searchtrack.prediction import GaussianProcessPredictor\n"
        "load_predictor('gp-rbf')\n"
        "print('sklearn' in sys.modules)\n"
    )
    assert out.splitlines() == ["False False", "True"]
