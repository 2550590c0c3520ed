"""Recorded missions: the replay file format (:mod:`.format`) and the engine's recorder
(:mod:`.recorder`). Viewers (video, HTML) are in :mod:`searchtrack.viz`."""

from searchtrack.replay.format import FORMAT_VERSION, REPLAY_SUFFIX, TABLES, Replay

__all__ = ["FORMAT_VERSION", "REPLAY_SUFFIX", "TABLES", "Replay"]
