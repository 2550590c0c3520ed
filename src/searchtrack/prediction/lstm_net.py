"""The torch form of the LSTM-MLP network, used for training only (imports torch)."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from searchtrack.prediction.base import DT_S, FUTURE_STEPS
from searchtrack.prediction.lstm import (
    HEADING_FIT_STEPS,
    WEIGHT_KEYS,
    LSTMArchitecture,
    cv_basis,
    heading_weights,
)


class LSTMNet(nn.Module):
    """One LSTM layer, then Linear-ReLU-Dropout-Linear-ReLU-Dropout-Linear to 15 × 2 outputs.

    Takes (B, 10, 2) histories already shifted to their last point; returns (B, 15, 2) in the
    same local frame [m]. Mirrors :class:`~searchtrack.prediction.lstm.LSTMPredictor`
    (velocity inputs, constant-velocity residual and heading frame as the architecture says).
    """

    def __init__(self, arch: LSTMArchitecture) -> None:
        super().__init__()
        self.arch = arch
        self.lstm = nn.LSTM(
            input_size=arch.input_size, hidden_size=arch.hidden_size, batch_first=True
        )
        m1, m2 = arch.mlp_sizes
        self.mlp = nn.Sequential(
            nn.Linear(arch.hidden_size, m1),
            nn.ReLU(),
            nn.Dropout(arch.dropout),
            nn.Linear(m1, m2),
            nn.ReLU(),
            nn.Dropout(arch.dropout),
            nn.Linear(m2, FUTURE_STEPS * 2),
        )

        # Not a parameter and not saved: it is fixed by PAST_STEPS, FUTURE_STEPS and DT_S.
        self.register_buffer(
            "cv_basis", torch.from_numpy(cv_basis().astype(np.float32)), persistent=False
        )
        fit = heading_weights().astype(np.float32)
        self.register_buffer("heading_weights", torch.from_numpy(fit), persistent=False)

    def forward(self, local_histories: torch.Tensor) -> torch.Tensor:
        turns = None
        if self.arch.heading_frame:
            turns = self._heading_turns(local_histories)
            local_histories = torch.einsum("nij,nkj->nki", turns, local_histories)
        x = local_histories
        if self.arch.velocity_inputs:
            vel = torch.diff(x, dim=1, prepend=x[:, :1]) / DT_S
            x = torch.cat([x, vel], dim=-1)
        _, (h_n, _) = self.lstm(x)
        out = self.mlp(h_n[-1]).view(-1, FUTURE_STEPS, 2)
        if self.arch.cv_residual:
            out = out + torch.einsum("jk,bkd->bjd", self.cv_basis, local_histories)
        if turns is not None:
            out = torch.einsum("nji,nkj->nki", turns, out)
        return out

    def _heading_turns(self, local: torch.Tensor) -> torch.Tensor:
        """Per history, the rotation (B, 2, 2) turning its heading onto +x (the identity for
        one that has not moved), as :func:`~searchtrack.prediction.lstm.heading_cos_sin`."""
        v = torch.einsum("k,nkd->nd", self.heading_weights, local[:, -HEADING_FIT_STEPS:])
        speed = torch.linalg.vector_norm(v, dim=-1)
        moving = speed > 0
        safe = torch.where(moving, speed, torch.ones_like(speed))
        c = torch.where(moving, v[:, 0] / safe, torch.ones_like(speed))
        s = torch.where(moving, v[:, 1] / safe, torch.zeros_like(speed))
        return torch.stack([torch.stack([c, s], -1), torch.stack([-s, c], -1)], -2)


def state_to_numpy(net: LSTMNet) -> dict[str, np.ndarray]:
    """The network's weights as float32 numpy arrays keyed like the shipped .npz files."""
    state = net.state_dict()
    return {k: state[k].detach().cpu().numpy().astype(np.float32) for k in WEIGHT_KEYS}
