"""LSTM-MLP trajectory predictor (SPEC §7), run in numpy from shipped weights.

Network: one LSTM layer over the 10 observed points, its last hidden state fed to a three-layer
MLP (ReLU, dropout between layers while training) whose 30 outputs are the 15 future points.
The input is made translation invariant by subtracting the last observed point; the output is
in that local frame and is shifted back.

Two choices beyond SPEC §7, both on by default and recorded with the weights
(:class:`LSTMArchitecture`):

- ``velocity_inputs``: each LSTM step sees the local position and the step velocity
  (p_k − p_{k−1}) / DT_S, 4 numbers instead of 2;
- ``cv_residual``: the MLP's 30 outputs are added to the constant-velocity extrapolation of
  :class:`~searchtrack.prediction.constant_velocity.ConstantVelocityPredictor` (least-squares
  velocity), so the network learns the deviation from a straight line.

Without them, a network trained as the spec says for as long as our CPU budget allows (300
epochs over 80 000 samples) was worse than constant velocity on both held-out test sets (see
``searchtrack/data/predictors/README.md``).

A third, off by default and on in ``lstm-ade`` and ``lstm-track``: ``heading_frame`` turns
each history so that its heading points along +x, and the prediction back.

Inference is written in numpy (float32) from the trained weights, so that loading and running
a predictor never imports torch; for 10 targets it takes about as long as a single-threaded
``torch.inference_mode`` forward pass, a few hundred microseconds (``bench/bench_prediction.py``).
The torch module used for training is in :mod:`searchtrack.prediction.lstm_net`; the two are
checked against each other in the tests.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from searchtrack.prediction.base import DT_S, FUTURE_STEPS, Predictor, to_local


@dataclass(frozen=True)
class LSTMArchitecture:
    """Sizes of the LSTM-MLP network."""

    hidden_size: int = 64
    """Width of the LSTM state."""
    mlp_sizes: tuple[int, int] = (128, 64)
    """Widths of the MLP's two hidden layers (its third layer outputs FUTURE_STEPS × 2)."""
    dropout: float = 0.4
    """Dropout probability after each hidden MLP layer, training only."""
    velocity_inputs: bool = True
    """Feed step velocities [m/s] to the LSTM next to the local positions [m]."""
    cv_residual: bool = True
    """Add the network's output to the constant-velocity extrapolation."""
    heading_frame: bool = False
    """Turn each local history so that its heading (the least-squares velocity over the last
    :data:`HEADING_FIT_STEPS` points) points along +x before the network sees it, and turn
    the prediction back: the network is rotation invariant by construction and sees every
    walker going the same way."""

    @property
    def input_size(self) -> int:
        """Features per LSTM step."""
        return 4 if self.velocity_inputs else 2

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form."""
        d = asdict(self)
        d["mlp_sizes"] = list(self.mlp_sizes)
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LSTMArchitecture:
        """Inverse of :meth:`to_dict` (``data`` as read back from JSON)."""
        m1, m2 = data.get("mlp_sizes", cls.mlp_sizes)
        return cls(
            hidden_size=int(data.get("hidden_size", cls.hidden_size)),
            mlp_sizes=(int(m1), int(m2)),
            dropout=float(data.get("dropout", cls.dropout)),
            # Files written before these options existed hold the plain SPEC network.
            velocity_inputs=bool(data.get("velocity_inputs", False)),
            cv_residual=bool(data.get("cv_residual", False)),
            heading_frame=bool(data.get("heading_frame", False)),
        )


def cv_basis() -> np.ndarray:
    """Matrix B (FUTURE_STEPS, PAST_STEPS) with B @ local_history = CV extrapolation per axis.

    Row j is (j + 1)·DT_S times the least-squares velocity weights of
    :class:`~searchtrack.prediction.constant_velocity.ConstantVelocityPredictor`; applied to a
    history shifted to its last point it gives that predictor's output in the local frame.
    """
    from searchtrack.prediction.constant_velocity import ConstantVelocityPredictor

    cv = ConstantVelocityPredictor()
    return cv._horizon_s[:, None] * cv._weights[None, :]


HEADING_FIT_STEPS = 6
"""Points of the history whose least-squares velocity defines the heading frame."""


def heading_weights() -> np.ndarray:
    """Weights w (HEADING_FIT_STEPS,) with Σ_k w_k p_k the heading velocity of a history's last
    HEADING_FIT_STEPS points (least squares, as ``cv-k6``) [1/s]."""
    from searchtrack.prediction.constant_velocity import ConstantVelocityPredictor

    return ConstantVelocityPredictor(HEADING_FIT_STEPS)._weights


def heading_cos_sin(local: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per local history, cos θ and sin θ of its heading θ, each (N, 1): (1, 0) for a history
    that has not moved. ``weights`` are :func:`heading_weights`."""
    v = np.einsum("k,nkd->nd", weights, local[:, -HEADING_FIT_STEPS:])
    speed = np.hypot(v[:, :1], v[:, 1:])
    moving = speed > 0
    safe = np.where(moving, speed, 1.0)
    return np.where(moving, v[:, :1] / safe, 1.0), np.where(moving, v[:, 1:] / safe, 0.0)


def turn(points: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """Points (N, K, 2) turned by the angle whose cosine and sine per row are ``cos``, ``sin``
    (N, 1)."""
    x, y = points[..., 0], points[..., 1]
    return np.stack([cos * x - sin * y, sin * x + cos * y], axis=-1)


def lstm_features(local: np.ndarray, arch: LSTMArchitecture) -> np.ndarray:
    """LSTM inputs (N, PAST_STEPS, arch.input_size) from histories shifted to their last point."""
    if not arch.velocity_inputs:
        return local
    vel = np.diff(local, axis=1, prepend=local[:, :1]) / DT_S
    return np.concatenate([local, vel], axis=-1)


WEIGHT_KEYS = (
    "lstm.weight_ih_l0",
    "lstm.weight_hh_l0",
    "lstm.bias_ih_l0",
    "lstm.bias_hh_l0",
    "mlp.0.weight",
    "mlp.0.bias",
    "mlp.3.weight",
    "mlp.3.bias",
    "mlp.6.weight",
    "mlp.6.bias",
)
"""State-dict keys of :class:`searchtrack.prediction.lstm_net.LSTMNet`, as stored in the .npz."""


class LSTMPredictor(Predictor):
    """LSTM-MLP predictor evaluated in numpy.

    Args:
        weights: arrays keyed by :data:`WEIGHT_KEYS` (a torch state dict converted to numpy).
        architecture: the network sizes the weights were trained with.
        name: registry name reported by the predictor.
        metadata: training config and test metrics that shipped with the weights.
    """

    def __init__(
        self,
        weights: dict[str, np.ndarray],
        architecture: LSTMArchitecture | None = None,
        name: str = "lstm",
        metadata: dict[str, object] | None = None,
    ) -> None:
        missing = [k for k in WEIGHT_KEYS if k not in weights]
        if missing:
            raise ValueError(f"LSTM weights lack {', '.join(missing)}")
        self.architecture = architecture or LSTMArchitecture()
        self.name = name
        self.metadata = dict(metadata or {})
        w = {k: np.asarray(weights[k], dtype=np.float64) for k in WEIGHT_KEYS}
        h = self.architecture.hidden_size
        if w["lstm.weight_hh_l0"].shape != (4 * h, h):
            raise ValueError(
                f"LSTM weights do not match hidden_size={h}: "
                f"weight_hh_l0 is {w['lstm.weight_hh_l0'].shape}"
            )
        # sigmoid(x) = (1 + tanh(x / 2)) / 2: halving the input, forget and output gate weights
        # lets one tanh over all four gates serve every step (PyTorch gate order: i, f, g, o).
        scale = np.full(4 * h, 0.5)
        scale[2 * h : 3 * h] = 1.0
        # The network runs in float32, as it was trained: for these small matrices numpy's
        # float32 kernels take about half the time of float64 ones.
        f32 = np.float32
        self._w_ih_t = (w["lstm.weight_ih_l0"].T * scale).astype(f32)  # (input_size, 4H)
        self._w_hh_t = (w["lstm.weight_hh_l0"].T * scale).astype(f32)  # (H, 4H)
        self._b = ((w["lstm.bias_ih_l0"] + w["lstm.bias_hh_l0"]) * scale).astype(f32)  # (4H,)
        self._gate_mul = np.where(scale == 0.5, 0.5, 1.0).astype(f32)
        self._gate_add = np.where(scale == 0.5, 0.5, 0.0).astype(f32)
        if self._w_ih_t.shape[0] != self.architecture.input_size:
            raise ValueError(
                f"LSTM weights take {self._w_ih_t.shape[0]} inputs per step; the architecture "
                f"says {self.architecture.input_size}"
            )
        self._mlp = [
            (w[f"mlp.{i}.weight"].T.astype(f32), w[f"mlp.{i}.bias"].astype(f32)) for i in (0, 3, 6)
        ]
        self._cv_basis = cv_basis() if self.architecture.cv_residual else None
        self._heading_weights = heading_weights()

    @classmethod
    def from_file(cls, weights_path: str | Path, name: str | None = None) -> LSTMPredictor:
        """Load weights from ``<stem>.npz`` and architecture/metadata from ``<stem>.json``.

        Only local files are read; nothing is fetched, nothing is unpickled.

        Raises:
            FileFormatError: either file is missing or unreadable, not what it should be, or
                the weights do not fit the architecture (the message names the file).
        """
        from searchtrack.errors import FileFormatError

        weights_path = Path(weights_path)
        meta_path = weights_path.with_suffix(".json")
        metadata: Any = {}
        if meta_path.exists():
            try:
                metadata = json.loads(meta_path.read_bytes())
            except (OSError, ValueError) as exc:
                raise FileFormatError(
                    f"{meta_path}: not a predictor metadata file ({exc})"
                ) from None
            if not isinstance(metadata, dict):
                raise FileFormatError(f"{meta_path}: not a predictor metadata file (no object)")
        try:
            arch = LSTMArchitecture.from_dict(metadata.get("architecture", {}))
        except (AttributeError, TypeError, ValueError):
            raise FileFormatError(
                f"{meta_path}: 'architecture' is not an LSTM architecture "
                "(hidden_size, mlp_sizes = [a, b], ...)"
            ) from None
        weights = _read_weights(weights_path)
        problem = weights_problem(weights, arch)
        if problem:
            raise FileFormatError(f"{weights_path}: {problem}")
        label = name or metadata.get("name", "lstm")
        return cls(weights, arch, name=str(label), metadata=metadata)

    def _predict(self, histories: np.ndarray) -> np.ndarray:
        local, origin = to_local(histories)
        heading = None
        if self.architecture.heading_frame:
            heading = heading_cos_sin(local, self._heading_weights)
            local = turn(local, heading[0], -heading[1])  # the heading onto +x
        n, steps, _ = local.shape
        hsize = self.architecture.hidden_size
        # Input projections for all time steps at once.
        feats = lstm_features(local, self.architecture).astype(np.float32)
        x_proj = feats @ self._w_ih_t + self._b  # (N, T, 4H)
        h = np.zeros((n, hsize), dtype=np.float32)
        c = np.zeros((n, hsize), dtype=np.float32)
        for t in range(steps):
            act = np.tanh(x_proj[:, t] + h @ self._w_hh_t) * self._gate_mul + self._gate_add
            i, f, g, o = (act[:, k * hsize : (k + 1) * hsize] for k in range(4))
            c = f * c + i * g
            h = o * np.tanh(c)
        z = h
        for k, (w_t, b) in enumerate(self._mlp):
            z = z @ w_t + b
            if k < 2:
                np.maximum(z, 0.0, out=z)
        out = z.reshape(n, FUTURE_STEPS, 2).astype(np.float64)
        if self._cv_basis is not None:
            out += self._cv_basis @ local  # (15, 10) @ (N, 10, 2) -> (N, 15, 2), in float64
        if heading is not None:
            out = turn(out, *heading)  # back to the world's axes
        return out + origin


def _read_weights(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a weights ``.npz`` (pickled objects refused), as float64."""
    import zipfile

    from searchtrack.errors import FileFormatError

    not_npz = f"{path}: not a predictor weights file (not an .npz archive)"
    try:
        with open(path, "rb") as fh:
            if fh.read(2) != b"PK":  # every .npz is a zip archive
                raise FileFormatError(not_npz)
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise FileFormatError(not_npz)
        with data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise FileFormatError(f"{path}: no such predictor weights file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise FileFormatError(f"{path}: not a predictor weights file ({exc})") from None
    out = {}
    for key, value in arrays.items():
        if value.dtype.kind not in "fiu":
            raise FileFormatError(f"{path}: {key} holds {value.dtype} values, not numbers")
        out[key] = value.astype(np.float64)
    return out


def weights_problem(weights: Mapping[str, np.ndarray], arch: LSTMArchitecture) -> str:
    """What makes ``weights`` unusable with ``arch`` (empty when nothing): a missing array,
    a shape that does not fit, a value that is not finite."""
    missing = [k for k in WEIGHT_KEYS if k not in weights]
    if missing:
        more = f" and {len(missing) - 2} more" if len(missing) > 2 else ""
        return f"weights lack {', '.join(missing[:2])}{more} (not LSTM predictor weights?)"
    h, (m1, m2) = arch.hidden_size, arch.mlp_sizes
    expected = {
        "lstm.weight_ih_l0": (4 * h, arch.input_size),
        "lstm.weight_hh_l0": (4 * h, h),
        "lstm.bias_ih_l0": (4 * h,),
        "lstm.bias_hh_l0": (4 * h,),
        "mlp.0.weight": (m1, h),
        "mlp.0.bias": (m1,),
        "mlp.3.weight": (m2, m1),
        "mlp.3.bias": (m2,),
        "mlp.6.weight": (2 * FUTURE_STEPS, m2),
        "mlp.6.bias": (2 * FUTURE_STEPS,),
    }
    for key, shape in expected.items():
        got = np.shape(weights[key])
        if got != shape:
            return (
                f"{key} is {got}, the architecture (hidden_size={h}, mlp_sizes=[{m1}, {m2}], "
                f"{arch.input_size} inputs) needs {shape}"
            )
        if not np.isfinite(weights[key]).all():
            return f"{key} holds values that are not finite"
    return ""


def shipped_weights_path(stem: str) -> Path:
    """Path of a shipped weights file, e.g. ``shipped_weights_path("lstm_pedestrian")``."""
    return Path(str(resources.files("searchtrack") / "data" / "predictors" / f"{stem}.npz"))
