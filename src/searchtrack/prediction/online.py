"""A predictor that adapts to the scene it watches, from what the people in it went on to do.

A network trained on other scenes carries their habits with it. How often a standing person sets
off within the next 3 s is the clearest case: 0.4 % of hotel's standing windows do, 28–40 % of
the training scenes'. No amount of training elsewhere tells a scene's own rate, but watching the
scene does: once a window's whole future has been seen (3 s after its last point), it shows how
well each way of predicting did there. :class:`OnlinePredictor` learns from such completed
windows alone, so it stays causal: a prediction made at time t uses only windows that ended by t.

It wraps a few experts (``lstm-online``: :class:`SceneLinearPredictor`, itself learned from the
scene, the network ``lstm-ade``, the last step ``cv-last`` and the least-squares ``cv``, which
noisy track histories suit best), and learns two things per speed class (the speed over the last
0.6 s of a history, classes split at :data:`SPEED_EDGES_MPS`):

1. **A scale per expert.** The displacement an expert predicts from the last observed point is
   multiplied by a factor ``a`` fitted to the completed windows of that class, least squares
   reweighted once by each step's error (one IRLS step: the fit then follows the L2 distance that
   ADE measures, not its square), drawn towards 1 by :attr:`prior_windows` windows' worth of
   evidence, and kept within :data:`SCALE_BOUNDS`. A class of people who wait learns ``a`` near 0
   ("stays where seen"); one of people who walk on learns ``a`` near 1.
2. **A weighting over the candidates**: each expert scaled, each as it is, and the mean of the
   first two as they are. Their weights are exponential in minus :attr:`eta` times each
   candidate's summed ADE over the class's completed windows (the exponentially weighted average
   forecaster, whose loss stays close to the best candidate's), so that a scene where the last
   step beats the network (the spline-annotated UCY scenes) moves its weight there, and one seen
   through noisy tracks to the least-squares fit.

The experts, candidates and weighting were chosen by their average over the five training scenes,
each scored with a network trained without it (``bench/predictor_loso.py``), on true and on
Kalman-track histories; hotel was looked at too while comparing
(``src/searchtrack/data/predictors/README.md`` says what each variant gave).

Before it has watched anything every candidate has the same weight and each scale is 1: the
predictor is then a fixed blend of its experts.

:class:`SceneLinearPredictor` learns what the other experts cannot: the layout of the scene, which
the pedestrian data sets do not ship. It fits, from the same completed windows, one linear map per
speed class and heading sector from a history to its future, in the scene's own frame (not
turned to the walker's heading), so that it can learn that people here walk along the pavement,
or turn into a doorway from one side only.

In a mission each agent owns its own instance and feeds it windows cut from its own tracks'
estimates (``hybrid``), so nothing it learns passes between agents outside the radio.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from searchtrack.prediction.base import DT_S, FUTURE_STEPS, PAST_STEPS, Predictor, check_points
from searchtrack.prediction.datasets import WINDOW_STEPS

SPEED_EDGES_MPS = (0.1, 0.2, 0.4, 0.7, 1.0, 1.4)
"""Edges [m/s] of the speed classes (speed over the last 0.6 s of a history)."""
SPEED_SPAN_STEPS = 3
"""Steps over which a history's speed is measured (0.6 s)."""
_SPEED_EDGES = np.asarray(SPEED_EDGES_MPS, dtype=float)
_SPEED_EDGES.flags.writeable = False
SCALE_BOUNDS = (-1.0, 3.0)
"""Bounds of an expert's scale. Outside them a class has too few windows to tell behaviour from
chance: an expert that predicts almost no motion for the first windows of a class would otherwise
get a scale that makes its next, larger displacement absurd."""


def recent_steps(histories: np.ndarray) -> np.ndarray:
    """Displacement (N, 2) [m] over the last :data:`SPEED_SPAN_STEPS` steps of each history."""
    return histories[:, -1] - histories[:, -1 - SPEED_SPAN_STEPS]


def history_speeds(histories: np.ndarray, steps: np.ndarray | None = None) -> np.ndarray:
    """Speed [m/s] over the last :data:`SPEED_SPAN_STEPS` steps of each history, (N,), from
    their :func:`recent_steps` (worked out here unless given)."""
    step = recent_steps(histories) if steps is None else steps
    return np.hypot(step[:, 0], step[:, 1]) / (SPEED_SPAN_STEPS * DT_S)


def speed_classes(histories: np.ndarray, steps: np.ndarray | None = None) -> np.ndarray:
    """Speed class (N,) of each history: the number of :data:`SPEED_EDGES_MPS` below its
    :func:`history_speeds`."""
    return np.searchsorted(_SPEED_EDGES, history_speeds(histories, steps))


class OnlinePredictor(Predictor):
    """Experts rescaled and weighted per speed class from completed windows of the scene.

    Args:
        experts: at least two predictors; the candidates are each scaled, each as it is, and
            the mean of the first two.
        name: registry name.
        prior_windows: completed windows' worth of evidence each scale is drawn towards 1 by.
        eta: how sharply the candidates' weights follow their summed ADE [1/m].
        floor_m: the smallest step error of the reweighting [m] (a step predicted exactly
            would otherwise weigh without bound).
    """

    learns_online = True

    def __init__(
        self,
        experts: Sequence[Predictor],
        name: str = "online",
        prior_windows: float = 5.0,
        eta: float = 1.0,
        floor_m: float = 0.05,
    ) -> None:
        if len(experts) < 2:
            raise ValueError("need at least two experts")
        if not (prior_windows >= 0 and eta >= 0 and floor_m > 0):
            raise ValueError("prior_windows and eta must be >= 0 and floor_m > 0")
        self.experts, self.name = tuple(experts), name
        self.prior_windows, self.eta = float(prior_windows), float(eta)
        self.floor_m = float(floor_m)
        self.edges = _SPEED_EDGES  # the speed classes' edges (read-only, shared)
        self._learners = tuple(e for e in self.experts if e.learns_online)
        self.reset()

    def reset(self) -> None:
        """Forget the scene: every scale back to 1, every weight equal, and every expert that
        learns online reset too."""
        for expert in self._learners:
            expert.reset()  # type: ignore[attr-defined]
        n_classes, n_experts = self.edges.size + 1, len(self.experts)
        # Per class and expert: Σ g·x·y and Σ g·x·x of the reweighted least squares, and the
        # completed windows counted.
        self._num = np.zeros((n_classes, n_experts))
        self._den = np.zeros((n_classes, n_experts))
        self._seen = np.zeros(n_classes)
        # Per class and candidate: summed ADE [m] over the completed windows.
        self._loss = np.zeros((n_classes, self.n_candidates))
        self._cached: tuple[np.ndarray, np.ndarray] | None = None  # (scales, weights)

    @property
    def n_candidates(self) -> int:
        """Candidates weighted: each expert scaled, each as it is, the mean of the first two."""
        return 2 * len(self.experts) + 1

    @property
    def windows_seen(self) -> int:
        """Completed windows learned from since the last :meth:`reset`."""
        return int(self._seen.sum())

    def scales(self) -> np.ndarray:
        """Current scale of each expert per speed class, (classes, experts)."""
        seen = self._seen[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_den = np.where(seen > 0, self._den / np.maximum(seen, 1), 0.0)
            prior = self.prior_windows * mean_den
            a = (self._num + prior) / (self._den + prior)
        return np.clip(np.where((seen > 0) & (self._den + prior > 0), a, 1.0), *SCALE_BOUNDS)

    def weights(self) -> np.ndarray:
        """Current weight of each candidate per speed class, (classes, candidates), rows
        summing to 1."""
        rel = self._loss - self._loss.min(axis=1, keepdims=True)
        w = np.exp(-self.eta * rel)
        return w / w.sum(axis=1, keepdims=True)

    def _classes(self, histories: np.ndarray) -> np.ndarray:
        return speed_classes(histories)

    def _displacements(self, histories: np.ndarray) -> np.ndarray:
        """Each expert's predicted displacement from the last point, (N, E, FUTURE_STEPS, 2)."""
        last = histories[:, -1:, :]
        return np.stack([e.predict(histories) - last for e in self.experts], axis=1)

    @staticmethod
    def _candidates(disp: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """Candidate displacements (N, 2E + 1, FUTURE_STEPS, 2) from the experts' (N, E, F, 2)
        and their scales (N, E)."""
        scaled = disp * scale[:, :, None, None]
        mean = disp[:, :2].mean(axis=1, keepdims=True)
        return np.concatenate([scaled, disp, mean], axis=1)

    def _predict(self, histories: np.ndarray) -> np.ndarray:
        if self._cached is None:  # the state changes only when it observes
            self._cached = (self.scales(), self.weights())
        scales, weights = self._cached
        k = self._classes(histories)
        cands = self._candidates(self._displacements(histories), scales[k])
        disp = np.einsum("nc,ncfd->nfd", weights[k], cands)
        return histories[:, -1:, :] + disp

    def observe(self, windows: np.ndarray) -> None:
        """Learn from completed windows (N, PAST_STEPS + FUTURE_STEPS, 2) [m]: a history and the
        positions that followed it, DT_S apart.

        The candidates are scored with the state from before this call, then the scales are
        refitted and the experts that learn online observe the windows, so a window never grades
        a fit it took part in.

        Raises:
            PredictionInputError: bad shape, type or non-finite values.
        """
        arr = check_points(windows, WINDOW_STEPS, "windows")
        if len(arr) == 0:
            return
        self._cached = None
        past = arr[:, :PAST_STEPS]
        truth = arr[:, PAST_STEPS:] - past[:, -1:, :]  # (N, F, 2) displacement that followed
        k = self._classes(past)
        disp = self._displacements(past)
        scale = self.scales()[k]
        cands = self._candidates(disp, scale)
        ade = np.linalg.norm(cands - truth[:, None], axis=-1).mean(axis=-1)  # (N, candidates)
        np.add.at(self._loss, k, ade)
        # One reweighted least-squares step per expert: each step weighs 1 / its error under
        # the current scale (floored), so the fit follows the L2 distance.
        err = np.linalg.norm(disp * scale[:, :, None, None] - truth[:, None], axis=-1)
        g = 1.0 / np.maximum(err, self.floor_m)  # (N, E, F)
        num = np.einsum("nef,nefd,nfd->ne", g, disp, truth)
        den = np.einsum("nef,nefd,nefd->ne", g, disp, disp)
        np.add.at(self._num, k, num)
        np.add.at(self._den, k, den)
        np.add.at(self._seen, k, 1.0)
        for expert in self._learners:
            expert.observe(arr)  # type: ignore[attr-defined]


_FEATURES = 2 * (PAST_STEPS - 1)
"""Inputs of :class:`SceneLinearPredictor`: the earlier points of a history relative to its last."""
_OUTPUTS = 2 * FUTURE_STEPS


class SceneLinearPredictor(Predictor):
    """Linear maps from a history to its future, fitted to the scene's completed windows.

    The input is a history's 9 earlier points relative to its last one, the output the 15
    future points relative to it, both in the scene's own frame, x and y side by side (18 → 30).
    Every constant-velocity variant is such a map, the same for both axes. Left free to treat
    the axes differently, the map also learns the scene's layout: people who walk along a
    pavement keep to its direction, and people in a doorway turn one way.

    A linear map is odd, though: the history walked backwards gets the prediction turned back,
    so one map cannot say that people heading east here turn north while those heading west go
    straight on. Hence one map per speed class (:func:`history_speeds`,
    :data:`SPEED_EDGES_MPS`) and heading sector (``heading_sectors`` equal sectors of the
    direction over the same last 0.6 s), each a weighted least-squares fit to its completed
    windows:

    - each window weighs 1 / its ADE under the maps from before it was seen (floored at
      ``floor_m``), so the fit follows the L2 distance of ADE rather than its square, as
      :class:`OnlinePredictor`'s scales do;
    - each sector's map is drawn towards its speed class's map, and that one towards the map of
      all windows together, each by ``prior_windows`` windows' worth of evidence (an average
      window of the scene), so a class or sector seen rarely keeps the map above it;
    - the map of all windows is drawn towards ``cv-last`` by a ridge of ``ridge`` times the mean
      squared input, so a scene barely watched predicts the last step.

    Before it has watched anything it is ``cv-last``. Its state is a few sums per sector, and
    :meth:`reset` forgets them. The experts, weighting and priors were chosen on the five ETH/UCY
    training scenes (``src/searchtrack/data/predictors/README.md``).

    Args:
        name: registry name.
        prior_windows: evidence [windows] each map is drawn towards the one above it by.
        ridge: relative ridge pulling the map of all windows towards the last step.
        floor_m: the smallest window error of the reweighting [m].
        heading_sectors: sectors of heading per speed class (1: speed classes only).
    """

    learns_online = True

    def __init__(
        self,
        name: str = "linear-online",
        prior_windows: float = 100.0,
        ridge: float = 1e-3,
        floor_m: float = 0.05,
        heading_sectors: int = 8,
    ) -> None:
        if not (prior_windows >= 0 and ridge > 0 and floor_m > 0 and heading_sectors >= 1):
            raise ValueError(
                "prior_windows must be >= 0, ridge and floor_m > 0, heading_sectors >= 1"
            )
        self.name = name
        self.prior_windows, self.ridge = float(prior_windows), float(ridge)
        self.floor_m = float(floor_m)
        self.sectors = int(heading_sectors)
        self.edges = _SPEED_EDGES  # the speed classes' edges (read-only, shared)
        # The last step as a map: future point k (k = 1..15) is k times the last step, i.e.
        # −k times the point before the last, relative to the last.
        last_step = np.zeros((_FEATURES, _OUTPUTS))
        k = np.arange(1, FUTURE_STEPS + 1, dtype=float)
        for d in range(2):
            last_step[2 * (PAST_STEPS - 2) + d, d::2] = -k
        self._last_step = last_step
        self.reset()

    def reset(self) -> None:
        """Forget the scene: every map back to the last step."""
        n = (self.edges.size + 1) * self.sectors
        self._xx = np.zeros((n, _FEATURES, _FEATURES))  # Σ g·x·xᵀ per speed class and sector
        self._xy = np.zeros((n, _FEATURES, _OUTPUTS))  # Σ g·x·yᵀ per speed class and sector
        self._seen = np.zeros(n)
        self._maps: np.ndarray | None = None

    @property
    def windows_seen(self) -> int:
        """Completed windows learned from since the last :meth:`reset`."""
        return int(self._seen.sum())

    def maps(self) -> np.ndarray:
        """Current map of each speed class and heading sector, (classes · sectors, 18, 30),
        class-major: future = input @ map."""
        if self._maps is not None:
            return self._maps
        eye = np.eye(_FEATURES)
        classes = self.edges.size + 1
        xx, xy, n = self._xx.sum(axis=0), self._xy.sum(axis=0), self._seen.sum()
        mean_sq = np.trace(xx) / _FEATURES if n > 0 else 1.0
        ridge = (self.ridge * mean_sq + 1e-12) * eye
        pooled = np.linalg.solve(xx + ridge, xy + ridge @ self._last_step)
        prior = self.prior_windows * (xx / max(n, 1.0) + 1e-9 * eye)
        shape = (classes, self.sectors)
        class_xx = self._xx.reshape(*shape, _FEATURES, _FEATURES).sum(axis=1)
        class_xy = self._xy.reshape(*shape, _FEATURES, _OUTPUTS).sum(axis=1)
        maps = np.linalg.solve(class_xx + prior, class_xy + (prior @ pooled)[None])
        if self.sectors > 1:
            parent = np.repeat(prior @ maps, self.sectors, axis=0)
            maps = np.linalg.solve(self._xx + prior, self._xy + parent)
        self._maps = maps
        return maps

    def _classes(self, histories: np.ndarray) -> np.ndarray:
        """Speed class times sectors plus heading sector of each history."""
        step = recent_steps(histories)
        speed = speed_classes(histories, step)
        if self.sectors == 1:
            return speed
        turn = (np.arctan2(step[:, 1], step[:, 0]) + np.pi) / (2 * np.pi)
        sector = np.minimum((turn * self.sectors).astype(np.int64), self.sectors - 1)
        return speed * self.sectors + sector

    @staticmethod
    def _inputs(histories: np.ndarray) -> np.ndarray:
        return (histories[:, :-1] - histories[:, -1:]).reshape(len(histories), _FEATURES)

    def _predict(self, histories: np.ndarray) -> np.ndarray:
        x = self._inputs(histories)
        out = np.einsum("nd,ndo->no", x, self.maps()[self._classes(histories)])
        return histories[:, -1:, :] + out.reshape(len(histories), FUTURE_STEPS, 2)

    def observe(self, windows: np.ndarray) -> None:
        """Learn from completed windows (N, PAST_STEPS + FUTURE_STEPS, 2) [m], as
        :meth:`OnlinePredictor.observe`.

        Raises:
            PredictionInputError: bad shape, type or non-finite values.
        """
        arr = check_points(windows, WINDOW_STEPS, "windows")
        if len(arr) == 0:
            return
        past = arr[:, :PAST_STEPS]
        x = self._inputs(past)
        y = (arr[:, PAST_STEPS:] - past[:, -1:, :]).reshape(len(arr), _OUTPUTS)
        k = self._classes(past)
        pred = np.einsum("nd,ndo->no", x, self.maps()[k])
        err = np.linalg.norm((pred - y).reshape(len(arr), FUTURE_STEPS, 2), axis=-1).mean(axis=-1)
        g = 1.0 / np.maximum(err, self.floor_m)
        np.add.at(self._xx, k, np.einsum("n,nd,ne->nde", g, x, x))
        np.add.at(self._xy, k, np.einsum("n,nd,no->ndo", g, x, y))
        np.add.at(self._seen, k, 1.0)
        self._maps = None
