"""The probes' shared command-line check: ``--help`` or too few arguments prints the probe's docstring."""

import sys


def require_args(doc: str, minimum: int) -> None:
    """Print ``doc`` and exit (0 for ``--help``, 2 for too few arguments) unless ``minimum`` arguments came."""
    args = sys.argv[1:]
    if "--help" in args or "-h" in args:
        print(doc)
        raise SystemExit(0)
    if len(args) < minimum:
        print(doc, file=sys.stderr)
        raise SystemExit(2)
