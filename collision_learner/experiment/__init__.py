"""The ``experiment`` command: its trials, sweeps on processes or a Ray cluster, and results as files."""
