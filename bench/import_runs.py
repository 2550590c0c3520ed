"""Load a ``runs.jsonl.gz`` export (``bench/export_runs.py``) back into a sweep folder, so that a
preset can be run again for some methods only and reported with the others' stored runs:

    python bench/import_runs.py results/comparative/runs.jsonl.gz runs/comparative \\
        --skip-method hybrid-plus
    searchtrack sweep comparative --out runs/comparative --filter method=hybrid-plus

The sweep runs only the keys the folder lacks. An export holds no payload nor code version, so
the imported runs are stored with an empty payload and the version ``export:<file name>``. Give
``--versions`` the code versions the export's runs were made with (the old report's
``summary.txt`` names them) so that the new report's summary lists them beside the versions of
the runs made afresh; without it the summary names the export.
"""

from __future__ import annotations

import argparse
import gzip
import json
from pathlib import Path

from searchtrack.experiments.store import ResultStore


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("export", help="a runs.jsonl.gz written by bench/export_runs.py")
    ap.add_argument("out", help="the sweep folder to create (must not hold a store yet)")
    ap.add_argument(
        "--skip-method",
        action="append",
        default=[],
        help="leave out this method label's runs (repeatable): those to run again",
    )
    ap.add_argument(
        "--versions",
        default=None,
        help="comma-separated code versions of the exported runs (default: export:<file name>)",
    )
    args = ap.parse_args()
    out = Path(args.out)
    if (out / "results.sqlite").exists():
        raise SystemExit(f"{out} holds a store already; import into a new folder")
    out.mkdir(parents=True, exist_ok=True)
    skip = set(args.skip_method)
    rows = []
    with gzip.open(args.export, "rt") as f:
        for line in f:
            r = json.loads(line)
            if r["labels"].get("method") in skip:
                continue
            rows.append(
                {
                    "key": r["key"],
                    "kind": "missions",
                    "status": "ok",
                    "labels": r["labels"],
                    "payload": {},
                    "metrics": r["metrics"],
                }
            )
    source = f"export:{Path(args.export).name}"
    with ResultStore(out) as store:
        n = store.add(rows, version=source)
        store.set_meta("version", args.versions or source)
    print(f"{n} runs -> {out} (skipped methods: {', '.join(sorted(skip)) or 'none'})")


if __name__ == "__main__":
    main()
