"""The learned policy as a method, the core package's independence of the RL extra, and the
training example (slow)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from searchtrack import Scenario
from searchtrack.errors import FileFormatError
from searchtrack.methods import make_method, method_names
from searchtrack.sim.engine import run_mission

ROOT = Path(__file__).resolve().parents[2]


def test_rl_policy_is_a_registered_method_with_shipped_weights():
    assert "rl-policy" in method_names()
    sc = Scenario.build({"map": {"env": "open"}, "agents": {"count": 2}, "targets": {"count": 2},
                         "cap_s": 60.0})  # fmt: skip
    r = run_mission(sc, "rl-policy", seed=4, record=False)
    assert r.metrics["mean_distance_m"] > 1.0
    assert r.metrics["method"] == "rl-policy"


def test_shipped_weights_have_a_training_record():
    from searchtrack.envs.policy import SHIPPED

    meta = json.loads(SHIPPED.with_suffix(".json").read_text())
    for key in ("hyper_parameters", "training_seeds", "env_steps", "train_wall_s", "evaluation"):
        assert key in meta


def test_bad_weights_are_a_clear_error(tmp_path):
    with pytest.raises(FileFormatError, match="policy weights"):
        make_method("rl-policy", {"weights": str(tmp_path / "none.npz")})


def test_the_core_package_does_not_import_the_rl_extra():
    code = (
        "import sys; import searchtrack.cli, searchtrack.methods.registry, searchtrack.envs;"
        "from searchtrack.sim.engine import run_mission;"
        "bad = [m for m in ('pettingzoo', 'gymnasium') if m in sys.modules]; print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.slow
def test_the_training_example_writes_its_outputs(tmp_path):
    pytest.importorskip("pettingzoo")
    script = ROOT / "examples" / "train_ppo.py"
    subprocess.run(
        [sys.executable, str(script), "--minutes", "0.05", "--missions-per-batch", "1",
         "--eval-seeds", "1", "--out", str(tmp_path)],
        check=True, capture_output=True, timeout=600,
    )  # fmt: skip
    for name in ("policy.npz", "policy.json", "learning_curve.png"):
        assert (tmp_path / name).is_file(), name
    meta = json.loads((tmp_path / "policy.json").read_text())
    assert meta["evaluation"]["held_seeds"] == [0, 0]
    assert meta["env_steps"] > 0
