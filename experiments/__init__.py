"""Options no shipped recipe uses, and the probe scripts, each with what it found (``python -m experiments.probes.NAME``)."""
