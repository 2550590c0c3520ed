"""Train a goal-choosing policy with PPO on the benchmark, then compare it with ``random``.

    python examples/train_ppo.py --minutes 12 --out runs/ppo

One network (:class:`searchtrack.envs.policy.GoalScorer`) is shared by every agent of the
PettingZoo env (``searchtrack.envs.parallel_env``): each agent's decisions are its own
trajectory, and all of them train the same parameters. Plain PPO (clipped objective, GAE,
entropy bonus) over batches of whole missions on training seeds; evaluation on held seeds the
training never sees (seeds 0 .. ``--eval-seeds`` − 1; training seeds start at 1 000 000).

Writes to ``--out``: ``policy.npz`` + ``policy.json`` (weights; record of seeds,
hyper-parameters, steps, time and final evaluation) and ``learning_curve.png``. The policy is
then a method: ``searchtrack run --method rl-policy --set method.params.weights=OUT/policy.npz``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from searchtrack import Scenario
from searchtrack.envs import parallel_env
from searchtrack.envs.policy import GoalScorer, save_policy
from searchtrack.sim.engine import run_mission

TRAIN_SEED0 = 1_000_000  # training missions use seeds from here on; held seeds are below


def collect(env, net: GoalScorer, seed: int, rng: np.random.Generator) -> tuple[dict, float]:
    """One mission with actions drawn from the policy: per-agent trajectories, mission time."""
    obs, _ = env.reset(seed=seed)
    traj = {a: {k: [] for k in ("state", "cand", "mask", "act", "logp", "val", "rew")}
            for a in env.possible_agents}  # fmt: skip
    while env.agents:
        names = list(env.agents)
        state = torch.as_tensor(np.stack([obs[a]["state"] for a in names]))
        cand = torch.as_tensor(np.stack([obs[a]["candidates"] for a in names]))
        mask = torch.as_tensor(np.stack([obs[a]["action_mask"] for a in names]).astype(bool))
        with torch.no_grad():
            logits, val = net(state, cand, mask)
        probs = torch.softmax(logits.double(), -1).numpy()
        acts = [int(rng.choice(p.size, p=p / p.sum())) for p in probs]
        logp = torch.log_softmax(logits, -1)[torch.arange(len(names)), torch.tensor(acts)]
        obs, rew, _, _, _ = env.step(dict(zip(names, acts, strict=True)))
        for i, a in enumerate(names):
            t = traj[a]
            t["state"].append(state[i])
            t["cand"].append(cand[i])
            t["mask"].append(mask[i])
            t["act"].append(acts[i])
            t["logp"].append(float(logp[i]))
            t["val"].append(float(val[i]))
            t["rew"].append(rew[a])
    return traj, env.driver.mission.t


def advantages(rew: list, val: list, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """GAE(λ) over one finished trajectory (the value after the last step is 0)."""
    r, v = np.array(rew), np.array([*val, 0.0])
    adv = np.zeros(len(r))
    run = 0.0
    for i in range(len(r) - 1, -1, -1):
        run = r[i] + gamma * v[i + 1] - v[i] + gamma * lam * run
        adv[i] = run
    return adv, adv + v[:-1]


def evaluate(scenario: Scenario, method, seeds: range) -> list[float]:
    """Mission time [s] of ``method`` (a name or a Method) on each held seed."""
    return [run_mission(scenario, method, seed=s, record=False).mission_time_s for s in seeds]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("runs/ppo"))
    ap.add_argument("--minutes", type=float, default=12.0, help="training wall-clock budget")
    ap.add_argument("--missions-per-batch", type=int, default=4)
    ap.add_argument("--eval-seeds", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    hp = {"lr": 1e-3, "gamma": 0.99, "lam": 0.95, "clip": 0.2, "epochs": 4, "minibatch": 256,
          "entropy": 0.005, "value_coef": 0.5, "hidden": 64,
          "missions_per_batch": args.missions_per_batch}  # fmt: skip
    scenario = Scenario.build(
        {"map": {"env": "open"}, "agents": {"count": 2}, "targets": {"count": 2}}
    )
    env = parallel_env(scenario)
    net = GoalScorer(hp["hidden"])
    opt = torch.optim.Adam(net.parameters(), lr=hp["lr"])
    curve: list[tuple[int, float, float]] = []  # (env steps, wall s, mean mission time)
    steps, missions, t0 = 0, 0, time.perf_counter()
    while time.perf_counter() - t0 < args.minutes * 60.0:
        batch = {k: [] for k in ("state", "cand", "mask", "act", "logp", "adv", "ret")}
        times = []
        for _ in range(hp["missions_per_batch"]):
            traj, t_mission = collect(env, net, TRAIN_SEED0 + missions, rng)
            missions += 1
            times.append(t_mission)
            for t in traj.values():
                if not t["act"]:
                    continue
                adv, ret = advantages(t["rew"], t["val"], hp["gamma"], hp["lam"])
                for k in ("state", "cand", "mask", "act", "logp"):
                    batch[k].extend(t[k])
                batch["adv"].extend(adv)
                batch["ret"].extend(ret)
                steps += len(t["act"])
        state, cand = torch.stack(batch["state"]), torch.stack(batch["cand"])
        mask, act = torch.stack(batch["mask"]), torch.tensor(batch["act"])
        old_logp = torch.tensor(batch["logp"], dtype=torch.float32)
        adv = torch.tensor(np.array(batch["adv"]), dtype=torch.float32)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        ret = torch.tensor(np.array(batch["ret"]), dtype=torch.float32)
        n = len(act)
        for _ in range(hp["epochs"]):
            for idx in torch.randperm(n).split(hp["minibatch"]):
                logits, val = net(state[idx], cand[idx], mask[idx])
                logp_all = torch.log_softmax(logits, -1)
                logp = logp_all.gather(1, act[idx, None]).squeeze(1)
                ratio = torch.exp(logp - old_logp[idx])
                a = adv[idx]
                pg = -torch.min(ratio * a, ratio.clamp(1 - hp["clip"], 1 + hp["clip"]) * a).mean()
                ent = -(logp_all.exp() * logp_all).masked_fill(~mask[idx], 0.0).sum(-1).mean()
                loss = pg + hp["value_coef"] * ((val - ret[idx]) ** 2).mean() - hp["entropy"] * ent
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(net.parameters(), 0.5)
                opt.step()
        wall = time.perf_counter() - t0
        curve.append((steps, wall, float(np.mean(times))))
        print(f"{wall:6.0f} s  {steps:7d} steps  {missions:5d} missions  "
              f"mean mission time {np.mean(times):6.1f} s", flush=True)  # fmt: skip
    train_s = time.perf_counter() - t0

    args.out.mkdir(parents=True, exist_ok=True)
    record = {
        "scenario": {"map": "open", "agents": 2, "targets": 2, "cap_s": scenario.cap_s},
        "env": env.driver.spec.model_dump(),
        "hyper_parameters": hp,
        "seed": args.seed,
        "training_seeds": [TRAIN_SEED0, TRAIN_SEED0 + missions - 1],
        "missions": missions,
        "env_steps": steps,
        "train_wall_s": round(train_s, 1),
        "torch_threads": 1,
        "curve": curve,
    }
    weights = save_policy(net, args.out / "policy.npz", record)
    held = range(args.eval_seeds)
    from searchtrack.methods import make_method

    learned = evaluate(scenario, make_method("rl-policy", {"weights": str(weights)}), held)
    rand = evaluate(scenario, "random", held)
    record["evaluation"] = {
        "held_seeds": [held.start, held.stop - 1],
        "rl_policy_mission_time_s": learned,
        "random_mission_time_s": rand,
        "rl_policy_mean_s": float(np.mean(learned)),
        "random_mean_s": float(np.mean(rand)),
    }
    save_policy(net, weights, record)
    print(json.dumps(record["evaluation"], indent=1))
    plot(curve, float(np.mean(rand)), args.out / "learning_curve.png")


def plot(curve: list[tuple[int, float, float]], random_mean_s: float, path: Path) -> None:
    """Mean mission time of each training batch against env steps, ``random`` as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    c = np.array(curve).reshape(-1, 3)
    ax.plot(c[:, 0], c[:, 2], label="PPO (sampled actions, training seeds)")
    ax.axhline(random_mean_s, color="grey", ls="--", label="random (held seeds)")
    ax.set_xlabel("agent decisions")
    ax.set_ylabel("mission time [s]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
