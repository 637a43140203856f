"""`sightline study validate|run` and `sightline report` (registered by :mod:`cosim.cli`)."""

from __future__ import annotations

import typer


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add this module's commands to the main app and the `bench` group."""
