"""Inference time of every predictor for a batch of 10 targets (median over many calls).

Run: ``python bench/bench_prediction.py [--targets 10] [--calls 2000] [--threads 1]``.
GP predictors fit two GPs per target on every call, so they get far fewer calls. A predictor that
learns online (``lstm-online``) is timed after it has watched 200 windows, and its ``observe()``
of a batch of completed windows is timed too.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from searchtrack.prediction import (
    DT_S,
    FUTURE_STEPS,
    PAST_STEPS,
    available_predictors,
    load_predictor,
)


def histories(n: int, seed: int = 0, steps: int = PAST_STEPS) -> np.ndarray:
    """n random walkers at about 1 m/s, ``steps`` points each."""
    rng = np.random.default_rng(seed)
    heading = rng.uniform(-np.pi, np.pi, (n, 1)) + np.cumsum(rng.normal(0, 0.1, (n, steps)), 1)
    step = np.stack([np.cos(heading), np.sin(heading)], -1) * DT_S
    return np.cumsum(step, axis=1)


def median_call_s(fn, calls: int) -> float:
    fn()  # warm up (imports, caches)
    times = np.empty(calls)
    for i in range(calls):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times))


def torch_lstm_call(hist: np.ndarray):
    """The shipped LSTM run through torch instead of numpy, for comparison."""
    import torch

    from searchtrack.prediction.lstm import shipped_weights_path
    from searchtrack.prediction.lstm_net import LSTMNet

    net = LSTMNet(load_predictor("lstm").architecture).eval()
    with np.load(shipped_weights_path("lstm_pedestrian")) as state:
        net.load_state_dict({k: torch.from_numpy(state[k]) for k in state.files})

    def call():
        with torch.inference_mode():
            x = torch.from_numpy((hist - hist[:, -1:]).astype(np.float32))
            return net(x).numpy() + hist[:, -1:]

    return call


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=10)
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--gp-calls", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (torch row only)")
    args = parser.parse_args()
    hist = histories(args.targets)
    print(f"median time of one predict() call for {args.targets} targets")
    for name in available_predictors():
        p = load_predictor(name)
        calls = args.gp_calls if name.startswith("gp-") else args.calls
        if p.learns_online:
            windows = histories(200, seed=1, steps=PAST_STEPS + FUTURE_STEPS)
            p.observe(windows)  # type: ignore[attr-defined]
            batch = windows[: args.targets]
            t = median_call_s(lambda p=p, b=batch: p.observe(b), calls)  # type: ignore[attr-defined]
            print(f"  {name:<12} {t * 1e6:10.1f} µs   observe() of {args.targets} windows")
        t = median_call_s(lambda p=p: p.predict(hist), calls)
        print(f"  {name:<12} {t * 1e6:10.1f} µs   ({calls} calls)")
    try:
        import torch
    except ImportError:
        return
    torch.set_num_threads(args.threads)
    t = median_call_s(torch_lstm_call(hist), args.calls)
    print(f"  {'lstm/torch':<12} {t * 1e6:10.1f} µs   (same weights via torch.inference_mode)")


if __name__ == "__main__":
    main()
