"""``python -m searchtrack``: the ``searchtrack`` command."""

from searchtrack.cli import main

main()
