"""The predictor that learns from the scene it watches (``lstm-online``), and how it is scored."""

from __future__ import annotations

import numpy as np
import pytest

from searchtrack.prediction import (
    DT_S,
    FUTURE_STEPS,
    PAST_STEPS,
    ConstantVelocityPredictor,
    PredictionInputError,
    Predictor,
    load_predictor,
)
from searchtrack.prediction.datasets import (
    ETH_UCY_FILES,
    _data_dir,
    dataset_timed_windows,
    dataset_windows,
    read_eth_ucy_file,
    read_eth_ucy_timed,
    timed_tracks,
)
from searchtrack.prediction.evaluation import evaluate_online, tracked_windows
from searchtrack.prediction.online import (
    SCALE_BOUNDS,
    OnlinePredictor,
    SceneLinearPredictor,
    history_speeds,
)

WINDOW = PAST_STEPS + FUTURE_STEPS


def walkers(n: int, speed: tuple[float, float], seed: int = 0) -> np.ndarray:
    """n straight walkers (N, WINDOW, 2) at speeds drawn from ``speed`` [m/s]."""
    rng = np.random.default_rng(seed)
    heading = rng.uniform(-np.pi, np.pi, n)
    v = rng.uniform(*speed, n)[:, None] * np.stack([np.cos(heading), np.sin(heading)], -1)
    t = np.arange(WINDOW) * DT_S
    return rng.uniform(-20, 20, (n, 1, 2)) + t[None, :, None] * v[:, None, :]


def waiters(n: int, seed: int = 0) -> np.ndarray:
    """n people who drift slowly (0.05–0.09 m/s) for 2 s, then stand still."""
    w = walkers(n, (0.05, 0.09), seed)
    w[:, PAST_STEPS:] = w[:, PAST_STEPS - 1 : PAST_STEPS]
    return w


def online(base: Predictor | None = None, fallback: Predictor | None = None) -> OnlinePredictor:
    return OnlinePredictor(
        [base or ConstantVelocityPredictor(), fallback or ConstantVelocityPredictor(2)]
    )


def error(pred: Predictor, windows: np.ndarray) -> float:
    out = pred.predict(windows[:, :PAST_STEPS])
    return float(np.linalg.norm(out - windows[:, PAST_STEPS:], axis=-1).mean())


def test_before_watching_it_is_the_mean_of_its_two_experts():
    hist = walkers(6, (0.3, 1.5))[:, :PAST_STEPS] + np.random.default_rng(1).normal(
        0, 0.05, (6, PAST_STEPS, 2)
    )
    p = online()
    expected = 0.5 * (p.experts[0].predict(hist) + p.experts[1].predict(hist))
    np.testing.assert_allclose(p.predict(hist), expected, atol=1e-12)
    assert p.windows_seen == 0
    np.testing.assert_array_equal(p.scales(), 1.0)


def test_it_learns_that_people_of_this_scene_wait_and_others_walk_on():
    """A scene where slow drifters stop: after watching, slow histories are predicted to stay
    put, while walkers (another speed class) are still extrapolated."""
    p = online()
    before_slow = error(p, waiters(50, seed=4))
    for seed in range(10):  # a batch at a time, as a scene is watched
        p.observe(np.concatenate([waiters(20, seed=10 + seed), walkers(20, (1.0, 1.3), seed)]))
    assert p.windows_seen == 400
    after_slow = error(p, waiters(50, seed=4))
    assert after_slow < 0.2 * before_slow
    k_slow = int(np.searchsorted(p.edges, 0.07))
    assert p.scales()[k_slow].max() < 0.2  # "stays where it was seen"
    assert error(p, walkers(50, (1.0, 1.3), seed=5)) < 1e-6  # CV is exact on straight lines


def test_its_weight_moves_to_the_expert_that_does_better_here():
    class Lagging(Predictor):
        """Half the true speed: a poor expert on straight walkers."""

        name = "lagging"

        def _predict(self, histories):
            return ConstantVelocityPredictor(2).predict(histories) * 0.5 + histories[:, -1:] * 0.5

    p = online(base=Lagging())
    test = walkers(40, (0.8, 1.2), seed=7)
    blended = error(p, test)
    for seed in range(10):
        p.observe(walkers(40, (0.8, 1.2), seed=10 + seed))
    assert error(p, test) < 0.05 * blended
    k = int(np.searchsorted(p.edges, 1.0))
    assert p.weights()[k, [1, 3]].sum() > 0.99  # the fallback, scaled or as it is


def test_reset_forgets_and_observe_checks_its_input():
    p = online()
    p.observe(waiters(30))
    assert p.windows_seen == 30
    p.reset()
    assert p.windows_seen == 0
    np.testing.assert_array_equal(p.weights(), 1 / 5)
    for bad in (np.zeros((3, PAST_STEPS, 2)), np.full((2, WINDOW, 2), np.nan), "windows"):
        with pytest.raises(PredictionInputError):
            p.observe(bad)
    p.observe(np.zeros((0, WINDOW, 2)))
    assert p.windows_seen == 0


def test_history_speeds_use_the_last_0_6_s():
    h = np.zeros((1, PAST_STEPS, 2))
    h[0, -4:, 0] = [0.0, 0.1, 0.2, 0.3]
    h[0, :-4, 0] = -5.0  # earlier motion does not count
    assert history_speeds(h)[0] == pytest.approx(0.3 / 0.6)


def test_scoring_online_is_causal():
    """A window is shown to the predictor only once its whole future lies in the past."""

    class Spy(OnlinePredictor):
        def __init__(self):
            super().__init__([ConstantVelocityPredictor(), ConstantVelocityPredictor(2)], "spy")
            self.watched_until = -1  # the latest point of any window shown so far
            self.asked: list[tuple[int, int]] = []  # (time asked, watched_until then)

        def observe(self, windows):
            super().observe(windows)
            self.watched_until = max(self.watched_until, int(windows[:, -1, 0].max()))

        def _predict(self, histories):
            self.asked.append((int(histories[:, -1, 0].max()), self.watched_until))
            return super()._predict(histories)

    # Window i ends its history at step i and its future at step i + 15; x holds the step.
    n = 60
    ends = np.arange(n)
    windows = np.zeros((n, WINDOW, 2))
    windows[:, :, 0] = ends[:, None] - (PAST_STEPS - 1) + np.arange(WINDOW)[None, :]
    spy = Spy()
    evaluate_online(spy, windows, ends, windows, ends)
    assert [t for t, _ in spy.asked] == list(range(n))
    assert all(seen <= t for t, seen in spy.asked)
    assert spy.asked[-1][1] == n - 1  # ... and everything that had ended was shown
    assert spy.windows_seen == n - FUTURE_STEPS  # the last ones end after the last question
    with pytest.raises(ValueError, match="does not learn online"):
        evaluate_online(ConstantVelocityPredictor(), windows, ends, windows, ends)


def test_timed_windows_are_the_data_sets_windows_in_order():
    for name in ("hotel", "univ", "synthetic-test"):
        windows, ends = dataset_timed_windows(name)
        np.testing.assert_array_equal(windows, dataset_windows(name))
        assert ends.shape == (len(windows),) and ends.dtype == np.int64
    # univ's two files do not overlap in time: the second starts after the first ends.
    tracks = timed_tracks("univ")
    n_first = len(read_eth_ucy_file(_data_dir("eth_ucy", ETH_UCY_FILES["univ"][0])))
    first_end = max(s + len(t) for s, t in tracks[:n_first])
    assert min(s for s, _ in tracks[n_first:]) >= first_end


def test_read_timed_gives_each_stretch_its_start(tmp_path):
    f = tmp_path / "scene.txt"
    rows = [(0, 1, 0.0, 0.0), (10, 1, 0.4, 0.0), (40, 1, 9.0, 0.0), (50, 1, 9.4, 0.0)]
    rows += [(20, 2, 1.0, 1.0), (30, 2, 1.0, 1.4)]
    f.write_text("".join(f"{a}\t{b}\t{c}\t{d}\n" for a, b, c, d in rows))
    timed = read_eth_ucy_timed(f)
    # Frames are 0.04 s: frame 40 is step 8 (0.2 s each); each stretch upsampled to 0.2 s.
    assert [s for s, _ in timed] == [0, 8, 4]
    assert all(len(t) == 3 for _, t in timed)
    for (_, a), b in zip(timed, read_eth_ucy_file(f), strict=True):
        np.testing.assert_array_equal(a, b)


def test_tracking_the_whole_window_keeps_the_history_as_it_was():
    w = dataset_windows("hotel")[:200]
    part = tracked_windows(w, 0.2, 0.2, seed=3)
    whole = tracked_windows(w, 0.2, 0.2, seed=3, whole=True)
    np.testing.assert_array_equal(whole[:, :PAST_STEPS], part[:, :PAST_STEPS])
    assert not np.array_equal(whole[:, PAST_STEPS:], w[:, PAST_STEPS:])
    assert np.abs(whole[:, PAST_STEPS:] - w[:, PAST_STEPS:]).mean() < 0.5


def test_lstm_online_is_registered_and_new_each_time():
    a, b = load_predictor("lstm-online"), load_predictor("lstm-online")
    assert a.learns_online and a is not b and a.name == "lstm-online"
    assert [e.name for e in a.experts] == ["linear-online", "lstm-ade", "cv-last", "cv"]
    assert a.n_candidates == 9 and a.weights().shape == (len(a.edges) + 1, 9)
    assert load_predictor("linear-online").learns_online
    with pytest.raises(ValueError, match="two experts"):
        OnlinePredictor([ConstantVelocityPredictor()])
    assert not load_predictor("lstm-ade").learns_online


def test_a_predictors_sweep_scores_it_as_eval_predictors_does(tmp_path):
    """The sweep's runs watch the whole scene too: the same figures as eval-predictors."""
    from searchtrack.experiments.spec import build_sweep
    from searchtrack.experiments.store import ResultStore
    from searchtrack.experiments.sweep import run_sweep
    from searchtrack.prediction.evaluation import evaluate_predictors

    names = ["cv-k6", "lstm-online"]
    spec = build_sweep(
        {"kind": "predictors", "test_sets": ["hotel"], "predictors": names, "max_windows": 80},
        "p",
    )
    run_sweep(spec, tmp_path / "p", workers=1, progress=False)
    rows = ResultStore(tmp_path / "p", create=False).rows()
    swept = {r["labels"]["predictor"]: r["metrics"] for r in rows if r["status"] == "ok"}
    direct = evaluate_predictors({"hotel": tuple(names)}, max_windows=80)["hotel"]
    for name in names:
        for key, value in direct[name].items():
            # (BLAS may sum in another order under the sweep's thread settings)
            assert swept[name][key] == pytest.approx(value, rel=1e-6)


def test_on_noisy_histories_the_weight_moves_to_the_least_squares_fit():
    """Three experts: on jittery histories of straight walkers the last step is far off and the
    fit over the whole window is not; the candidates built on the fit take the weight."""
    rng = np.random.default_rng(3)

    def noisy(n: int, seed: int) -> np.ndarray:
        w = walkers(n, (1.0, 1.3), seed)
        w[:, :PAST_STEPS] += rng.normal(0, 0.1, (n, PAST_STEPS, 2))
        return w

    p = OnlinePredictor(
        [ConstantVelocityPredictor(6), ConstantVelocityPredictor(2), ConstantVelocityPredictor()]
    )
    for seed in range(10):
        p.observe(noisy(40, 20 + seed))
    k = int(np.searchsorted(p.edges, 1.15))
    w = p.weights()[k]
    assert w.shape == (7,) and w[[2, 5]].sum() > 0.9  # cv, scaled or as it is
    test = noisy(60, 99)
    assert error(p, test) < 1.1 * error(ConstantVelocityPredictor(), test)


def street_walkers(n: int, seed: int = 0) -> np.ndarray:
    """n people on a street along x: they keep their speed along it, and a sideways drift
    (towards a kerb) dies out within the window's history."""
    rng = np.random.default_rng(seed)
    t = np.arange(WINDOW) * DT_S
    vx = rng.choice([-1.0, 1.0], n) * rng.uniform(0.8, 1.4, n)
    vy0 = rng.uniform(-0.4, 0.4, n)
    y = vy0[:, None] * np.minimum(t, t[PAST_STEPS - 1])[None, :]  # sideways until the last point
    w = np.stack([vx[:, None] * t[None, :], y], axis=-1)
    return w + rng.uniform(-20, 20, (n, 1, 2))


def test_the_scene_linear_map_starts_as_the_last_step_and_learns_the_street():
    """Before watching it is cv-last; after watching a street where sideways motion stops, it
    predicts walkers going straight along the street, which no constant velocity does."""
    lin = SceneLinearPredictor()
    test = street_walkers(40, seed=1)
    np.testing.assert_allclose(
        lin.predict(test[:, :PAST_STEPS]),
        ConstantVelocityPredictor(2).predict(test[:, :PAST_STEPS]),
        atol=1e-9,
    )
    for seed in range(8):
        lin.observe(street_walkers(50, seed=10 + seed))
    assert lin.windows_seen == 400
    best_cv = min(error(ConstantVelocityPredictor(k), test) for k in (2, 3, 6, PAST_STEPS))
    assert error(lin, test) < 0.05 * best_cv
    assert best_cv > 0.1
    lin.reset()
    assert lin.windows_seen == 0
    with pytest.raises(PredictionInputError):
        lin.observe(np.zeros((2, PAST_STEPS, 2)))
    with pytest.raises(ValueError, match="ridge"):
        SceneLinearPredictor(ridge=0.0)


def test_experts_that_learn_online_observe_after_the_candidates_are_scored():
    """The wrapper passes each completed window on to its learning experts, after it has scored
    them with their maps from before; its reset resets them too."""

    class Recording(SceneLinearPredictor):
        def __init__(self):
            super().__init__()
            self.log: list[tuple[str, int]] = []

        def _predict(self, histories):
            self.log.append(("predict", self.windows_seen))
            return super()._predict(histories)

        def observe(self, windows):
            self.log.append(("observe", self.windows_seen))
            super().observe(windows)

    lin = Recording()
    p = OnlinePredictor([lin, ConstantVelocityPredictor(2)])
    batch = street_walkers(30, seed=2)
    p.observe(batch)
    # scored with the map of 0 windows first, then learned from the batch
    assert lin.log == [("predict", 0), ("observe", 0)]
    assert lin.windows_seen == 30 and p.windows_seen == 30
    p.reset()
    assert lin.windows_seen == 0


def test_scales_stay_within_their_bounds():
    """An expert that predicts almost no motion in the first windows of a class would get a
    scale of thousands from them; the scale is kept within SCALE_BOUNDS."""

    class Creeping(Predictor):
        name = "creeping"

        def _predict(self, histories):
            last = histories[:, -1:]
            return last + 1e-9 * (ConstantVelocityPredictor(2).predict(histories) - last)

    p = OnlinePredictor([Creeping(), ConstantVelocityPredictor(2)])
    p.observe(walkers(5, (1.0, 1.2), seed=3))
    assert p.scales().min() >= SCALE_BOUNDS[0] and p.scales().max() <= SCALE_BOUNDS[1]
    k = int(np.searchsorted(p.edges, 1.1))
    assert p.scales()[k, 0] == SCALE_BOUNDS[1]


def corner_walkers(n: int, seed: int = 0) -> np.ndarray:
    """n walkers along x at a corner: those heading east (+x) turn north at their last
    observed point, those heading west walk straight on."""
    rng = np.random.default_rng(seed)
    t = np.arange(WINDOW) * DT_S
    east = rng.random(n) < 0.5
    speed = rng.uniform(0.9, 1.2, n)
    w = np.zeros((n, WINDOW, 2))
    w[:, :, 0] = np.where(east, 1.0, -1.0)[:, None] * speed[:, None] * t[None, :]
    after = t[PAST_STEPS:] - t[PAST_STEPS - 1]
    w[east, PAST_STEPS:, 0] = w[east, PAST_STEPS - 1 : PAST_STEPS, 0]
    w[east, PAST_STEPS:, 1] = speed[east, None] * after[None, :]
    return w + rng.uniform(-20, 20, (n, 1, 2))


def test_heading_sectors_let_it_learn_a_turn_one_way_only():
    """A linear map is odd: it cannot tell east-walkers who turn from west-walkers who do not.
    Maps per heading sector can. (Slowly: the west-walkers, predicted exactly, weigh 20 times
    as much in the reweighting and set the prior each sector is drawn towards, hence the weak
    prior and the 2000 windows here.)"""
    test = corner_walkers(60, seed=1)
    errors = {}
    for sectors in (1, 8):
        lin = SceneLinearPredictor(prior_windows=5.0, heading_sectors=sectors)
        for seed in range(40):
            lin.observe(corner_walkers(50, seed=10 + seed))
        errors[sectors] = error(lin, test)
    assert errors[8] < 0.1 * errors[1]
    assert errors[1] > 0.3
    with pytest.raises(ValueError, match="heading_sectors"):
        SceneLinearPredictor(heading_sectors=0)
