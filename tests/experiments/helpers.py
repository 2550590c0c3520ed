"""Shared helpers of the experiments tests: fixtures and a store from CSV."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from searchtrack.experiments.store import ResultStore

FIXTURES = Path(__file__).parent / "fixtures"


def store_from_csv(csv_path: Path, folder: Path, meta: dict) -> ResultStore:
    """A results store in ``folder`` holding the rows of a fixture CSV."""
    labels_keys = (
        "env",
        "agents",
        "targets",
        "position_set",
        "rep",
        "method",
        "seed",
        "positions_seed",
    )
    metric_keys = (
        "mission_time_s",
        "completed",
        "tracked_ratio",
        "mean_tracking_time_s",
        "mean_distance_m",
    )
    rows = []
    with open(csv_path, newline="") as fh:
        for rec in csv.DictReader(fh):
            labels = {k: _value(rec[k]) for k in labels_keys}
            ok = rec["status"] == "ok"
            rows.append(
                {
                    "key": rec["key"],
                    "kind": "missions",
                    "status": rec["status"],
                    "labels": labels,
                    "payload": {},
                    "metrics": {k: _value(rec[k]) for k in metric_keys} if ok else None,
                    "error": rec["error"] or None,
                    "wall_time_s": 0.1,
                }
            )
    store = ResultStore(folder)
    store.add(rows, "test")
    for k, v in meta.items():
        store.set_meta(k, v if isinstance(v, str) else json.dumps(v))
    return store


def _value(text: str):
    if text in ("True", "False"):
        return text == "True"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text
