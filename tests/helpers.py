"""Helpers for any test: the command line in process, the bad-input contract, metrics without
wall-clock ones."""

from __future__ import annotations

from searchtrack.cli import main
from searchtrack.experiments.worker import WALL_KEYS


def cli(argv: list, capsys) -> tuple[int, str, str]:
    """Run ``main(argv)`` in process; return (exit code, stdout, stderr)."""
    capsys.readouterr()
    try:
        main([str(a) for a in argv])
        code = 0
    except SystemExit as exc:
        code = 0 if exc.code is None else exc.code
    out, err = capsys.readouterr()
    return code, out, err


def bad_input(argv: list, capsys) -> str:
    """Assert the bad-input contract (exit 2, nothing on stdout, one non-empty stderr line, no
    traceback) and return that line."""
    code, out, err = cli(argv, capsys)
    assert code == 2, (out, err)
    assert "Traceback" not in err and "Traceback" not in out
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].strip()
    assert out == ""
    return lines[0]


def without_wall(metrics: dict) -> dict:
    """Metrics that must agree between identical runs (the wall-clock ones dropped)."""
    return {k: v for k, v in metrics.items() if k not in WALL_KEYS}


def record_messages(mission) -> None:
    """Make ``mission``'s policies keep what they were handed: HQ's every tick as
    ``mission.hq.ticks`` (time, inbox, messages sent), each agent's every decision as
    ``policy.log`` (time, inbox, command). Their behaviour is unchanged."""
    hq = mission.hq
    if hq is not None:
        hq.ticks = []
        tick = hq.tick

        def recording_tick(view, inbox, ask):
            out = tick(view, inbox, ask)
            hq.ticks.append((view.t, list(inbox), out))
            return out

        hq.tick = recording_tick
    for pol in mission.agents:
        pol.log = []

        def recording_decide(view, inbox, pol=pol, decide=pol.decide):
            cmd = decide(view, inbox)
            pol.log.append((view.t, list(inbox), cmd))
            return cmd

        pol.decide = recording_decide
