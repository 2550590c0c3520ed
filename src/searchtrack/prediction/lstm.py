"""LSTM-MLP trajectory predictor (SPEC §7), run in numpy from shipped weights.

Network: one LSTM layer over the 10 observed points, its last hidden state fed to a three-layer
MLP (ReLU, dropout between layers while training) whose 30 outputs are the 15 future points.
The input is made translation invariant by subtracting the last observed point; the output is
in that local frame and is shifted back.

Inference is written in numpy from the trained weights instead of calling torch: for 10 targets
a torch forward pass costs a few hundred microseconds of per-call overhead, the numpy version a
few tens (see ``bench/bench_prediction.py``), and loading a predictor then never imports torch.
The torch module used for training is in :mod:`searchtrack.prediction.lstm_net`; the two are
checked against each other in the tests.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from searchtrack.prediction.base import FUTURE_STEPS, Predictor, to_local


@dataclass(frozen=True)
class LSTMArchitecture:
    """Sizes of the LSTM-MLP network."""

    hidden_size: int = 64
    """Width of the LSTM state."""
    mlp_sizes: tuple[int, int] = (128, 64)
    """Widths of the MLP's two hidden layers (its third layer outputs FUTURE_STEPS × 2)."""
    dropout: float = 0.4
    """Dropout probability after each hidden MLP layer, training only."""

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form."""
        d = asdict(self)
        d["mlp_sizes"] = list(self.mlp_sizes)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> LSTMArchitecture:
        """Inverse of :meth:`to_dict`."""
        sizes = data.get("mlp_sizes", cls.mlp_sizes)
        return cls(
            hidden_size=int(data.get("hidden_size", cls.hidden_size)),  # type: ignore[arg-type]
            mlp_sizes=tuple(int(s) for s in sizes),  # type: ignore[union-attr,arg-type]
            dropout=float(data.get("dropout", cls.dropout)),  # type: ignore[arg-type]
        )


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


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # overflow-free form of 1 / (1 + e^-x)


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
        self._w_ih_t = w["lstm.weight_ih_l0"].T.copy()  # (2, 4H)
        self._w_hh_t = w["lstm.weight_hh_l0"].T.copy()  # (H, 4H)
        self._b = w["lstm.bias_ih_l0"] + w["lstm.bias_hh_l0"]  # (4H,)
        self._mlp = [(w[f"mlp.{i}.weight"].T.copy(), w[f"mlp.{i}.bias"].copy()) for i in (0, 3, 6)]

    @classmethod
    def from_file(cls, weights_path: str | Path, name: str | None = None) -> LSTMPredictor:
        """Load weights from ``<stem>.npz`` and architecture/metadata from ``<stem>.json``.

        Only local files are read; nothing is fetched.
        """
        weights_path = Path(weights_path)
        meta_path = weights_path.with_suffix(".json")
        metadata = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        arch = LSTMArchitecture.from_dict(metadata.get("architecture", {}))
        with np.load(weights_path) as data:
            weights = {k: data[k] for k in data.files}
        return cls(weights, arch, name=name or metadata.get("name", "lstm"), metadata=metadata)

    def _predict(self, histories: np.ndarray) -> np.ndarray:
        local, origin = to_local(histories)
        n, steps, _ = local.shape
        hsize = self.architecture.hidden_size
        # Input projections for all time steps at once; PyTorch gate order is i, f, g, o.
        x_proj = local @ self._w_ih_t + self._b  # (N, T, 4H)
        h = np.zeros((n, hsize))
        c = np.zeros((n, hsize))
        for t in range(steps):
            gates = x_proj[:, t] + h @ self._w_hh_t
            i = _sigmoid(gates[:, :hsize])
            f = _sigmoid(gates[:, hsize : 2 * hsize])
            g = np.tanh(gates[:, 2 * hsize : 3 * hsize])
            o = _sigmoid(gates[:, 3 * hsize :])
            c = f * c + i * g
            h = o * np.tanh(c)
        z = h
        for k, (w_t, b) in enumerate(self._mlp):
            z = z @ w_t + b
            if k < 2:
                np.maximum(z, 0.0, out=z)
        return z.reshape(n, FUTURE_STEPS, 2) + origin


PREDICTOR_DATA = "searchtrack.data.predictors"
"""Package holding the shipped weights (``<stem>.npz`` + ``<stem>.json``)."""


def shipped_weights_path(stem: str) -> Path:
    """Path of a shipped weights file, e.g. ``shipped_weights_path("lstm_pedestrian")``."""
    return Path(str(resources.files("searchtrack") / "data" / "predictors" / f"{stem}.npz"))
