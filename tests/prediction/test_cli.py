"""The predictor commands."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from searchtrack.prediction.cli import app

runner = CliRunner()


def test_eval_predictors_json():
    result = runner.invoke(
        app,
        [
            "eval-predictors",
            "--json",
            "--max-windows",
            "12",
            "-t",
            "hotel",
            "-t",
            "synthetic-test",
            "-p",
            "lstm",
            "-p",
            "cv",
            "-p",
            "gp-linear",
        ],
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert set(data) == {"hotel", "synthetic-test"}
    for scores in data.values():
        assert set(scores) == {"lstm", "cv", "gp-linear"}
        for m in scores.values():
            assert set(m) == {"ade_mean", "ade_std", "fde_mean", "fde_std"}
            assert 0 < m["ade_mean"] < m["fde_mean"] + 1e-9 < 10


def test_eval_predictors_table():
    result = runner.invoke(
        app,
        [
            "eval-predictors",
            "--max-windows",
            "20",
            "-t",
            "drift-test",
            "-p",
            "lstm-drift",
            "-p",
            "cv",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "drift-test" in result.stdout
    assert "ADE" in result.stdout and "FDE" in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["eval-predictors", "-p", "nope"], "unknown predictor 'nope'"),
        (["eval-predictors", "-t", "nope"], "unknown test set 'nope'"),
        (["train-predictor", "nope"], "unknown preset 'nope'"),
        (["eval-predictors", "--max-windows", "-3"], "must not be negative"),
        (["eval-predictors", "--seed", "-1", "-t", "hotel", "-p", "cv"], "must not be negative"),
        (["train-predictor", "lstm", "--seed", "-1", "--epochs", "1"], "seed"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, message):
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    assert message in result.output
    assert len(result.output.strip().splitlines()) == 1


def test_train_predictor_rejects_unknown_config_keys(tmp_path):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"epoch": 3}))
    result = runner.invoke(app, ["train-predictor", "lstm", "--config", str(cfg)])
    assert result.exit_code == 2
    assert "epoch" in result.output and "cfg.json" in result.output


def test_eval_default_window_cap_matches_the_library():
    import inspect

    from searchtrack.prediction.cli import eval_predictors_cmd
    from searchtrack.prediction.evaluation import DEFAULT_MAX_WINDOWS

    default = inspect.signature(eval_predictors_cmd).parameters["max_windows"].default
    assert default == DEFAULT_MAX_WINDOWS


def test_eval_on_a_scene_file_and_on_track_histories(tmp_path):
    """A scene from a file scores as its own test set, the same as the shipped copy of it;
    Kalman-track histories make every predictor's error larger."""
    from searchtrack.prediction.datasets import ETH_UCY_FILES, _data_dir

    src = _data_dir("eth_ucy", ETH_UCY_FILES["hotel"][0])
    scene = tmp_path / "myhotel.txt"
    scene.write_text(src.read_text())
    base = ["eval-predictors", "--json", "--max-windows", "0", "-p", "cv", "-p", "cv-k6"]
    clean = runner.invoke(app, [*base, "--scene-file", str(scene), "-t", "hotel"])
    assert clean.exit_code == 0, clean.output
    data = json.loads(clean.stdout)
    assert data["myhotel"] == data["hotel"]
    noisy = runner.invoke(app, [*base, "--scene-file", str(scene), "--track-noise-m", "0.2"])
    assert noisy.exit_code == 0, noisy.output
    tracked = json.loads(noisy.stdout)["myhotel"]
    for name in ("cv", "cv-k6"):
        assert tracked[name]["ade_mean"] > data["hotel"][name]["ade_mean"]
    missing = runner.invoke(app, ["eval-predictors", "--scene-file", str(tmp_path / "no.txt")])
    assert missing.exit_code == 2 and "no.txt" in missing.output


def test_train_predictor_refuses_early_stopping_without_validation(tmp_path):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"patience": 3}))
    result = runner.invoke(
        app, ["train-predictor", "lstm", "--config", str(cfg), "--output", str(tmp_path / "m")]
    )
    assert result.exit_code == 2
    assert "cfg.json: patience needs a validation split" in result.output
    assert not (tmp_path / "m.npz").exists()
