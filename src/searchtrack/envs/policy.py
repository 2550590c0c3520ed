"""A small goal-scoring network shared by every agent, and its weights on disk.

The network scores each offered goal from that goal's features and the agent's state vector
(:mod:`searchtrack.envs.observation`): ``logit_k = head(mlp([candidate_k, state]))``, masked to
the offered slots; the value is read from the masked mean of the goal embeddings and the state.
Scoring slots with one shared MLP makes the policy indifferent to how many goals are offered
and to the slot they land in. It does not read the ``grid`` channels (kept for other learners).

Weights are stored as ``NAME.npz`` (the tensors, no pickle) beside ``NAME.json`` (the network
sizes, the env settings it was trained with and the training record).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from searchtrack.envs.observation import CANDIDATE_DIM, STATE_DIM
from searchtrack.errors import FileFormatError

#: The weights shipped with the package (trained by examples/train_ppo.py).
SHIPPED = Path(__file__).resolve().parent.parent / "data" / "policies" / "rl_open_2x2.npz"


class GoalScorer(nn.Module):
    """Policy and value heads over the offered goals (parameters shared across agents)."""

    def __init__(self, hidden: int = 64) -> None:
        super().__init__()
        self.hidden = hidden
        self.embed = nn.Sequential(
            nn.Linear(CANDIDATE_DIM + STATE_DIM, hidden),
            nn.Tanh(),
            nn.Linear(hidden, hidden),
            nn.Tanh(),
        )
        self.logit = nn.Linear(hidden, 1)
        self.value = nn.Sequential(
            nn.Linear(hidden + STATE_DIM, hidden), nn.Tanh(), nn.Linear(hidden, 1)
        )

    def forward(
        self, state: torch.Tensor, cand: torch.Tensor, mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Masked logits (B, K) (−1e9 where not offered) and values (B,)."""
        k = cand.shape[1]
        x = torch.cat([cand, state[:, None, :].expand(-1, k, -1)], dim=-1)
        h = self.embed(x)
        logits = self.logit(h).squeeze(-1)
        logits = torch.where(mask, logits, torch.full_like(logits, -1e9))
        m = mask.float()[..., None]
        pooled = (h * m).sum(1) / m.sum(1).clamp(min=1.0)
        value = self.value(torch.cat([pooled, state], dim=-1)).squeeze(-1)
        return logits, value

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray], rng: np.random.Generator | None = None) -> int:
        """The slot for one observation: the best (``rng`` None) or one drawn from the policy."""
        logits, _ = self(
            torch.as_tensor(obs["state"])[None],
            torch.as_tensor(obs["candidates"])[None],
            torch.as_tensor(obs["action_mask"].astype(bool))[None],
        )
        if rng is None:
            return int(torch.argmax(logits[0]))
        p = torch.softmax(logits[0].double(), dim=0).numpy()
        return int(rng.choice(p.size, p=p / p.sum()))


def save_policy(net: GoalScorer, path: str | Path, record: dict[str, Any]) -> Path:
    """Write ``path`` (.npz tensors) and its .json (sizes + ``record``); returns the .npz."""
    path = Path(path).with_suffix(".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **{k: v.detach().cpu().numpy() for k, v in net.state_dict().items()})
    meta = {"format": "searchtrack-goal-scorer-1", "hidden": net.hidden, **record}
    path.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")
    return path


def load_policy(path: str | Path | None = None) -> tuple[GoalScorer, dict[str, Any]]:
    """The network and its record from ``path`` (default: the shipped weights)."""
    path = Path(path) if path is not None else SHIPPED
    path = path.with_suffix(".npz")
    meta_path = path.with_suffix(".json")
    if not path.is_file() or not meta_path.is_file():
        raise FileFormatError(f"{path}: policy weights need {path.name} and {meta_path.name}")
    try:
        meta = json.loads(meta_path.read_text())
        net = GoalScorer(int(meta["hidden"]))
        with np.load(path) as data:
            state = {k: torch.as_tensor(data[k]) for k in data.files}
        net.load_state_dict(state)
    except (KeyError, ValueError, RuntimeError, OSError) as exc:
        raise FileFormatError(f"{path}: not goal-scorer weights ({exc})") from None
    net.eval()
    return net, meta
