"""The ``sightline`` command line (typer).

Commands live in the modules of this package (``nets``, ``sim``, ``render``, ``train``, ``study``), each
with ``register(app, bench)``; this module wires them together and turns user-input errors into one
line on stderr and exit code 2, with no traceback.
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import Annotated

import click
import typer
from pydantic import ValidationError

from sightline.core.config import format_validation_error
from sightline.core.errors import SightlineError
from sightline.studies.cli import nets, render, sim, study, train

app = typer.Typer(
    name="sightline",
    help="Collision-risk studies on SUMO: simulate, sense, train, score, report.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench = typer.Typer(help="Benchmarks that print figures (never asserted).", no_args_is_help=True)
app.add_typer(bench, name="bench")

for _module in (nets, sim, render, train, study):
    _module.register(app, bench)


def version_lines() -> list[str]:
    """``name version`` lines of what shapes results: the package, SUMO (libsumo and the ``sumo`` and
    ``netconvert`` binaries, which replay and build), torch and Python. Versions come from the
    installed distributions' metadata and the binaries' ``--version``; nothing heavy is imported."""
    import re
    import subprocess

    from sightline.cosim.simulate_job import package_versions
    from sightline.cosim.traci_replay import ReplayError, find_binary

    versions = package_versions()
    lines = [
        f"{name} {versions.get(name, 'not installed')}" for name in ("sightline", "libsumo", "eclipse-sumo")
    ]
    for binary in ("sumo", "netconvert"):
        try:
            out = subprocess.run(
                [find_binary(binary), "--version"], capture_output=True, text=True, timeout=30
            )
            found = re.search(rf"Eclipse SUMO {binary} (?:Version )?(\S+)", out.stdout)
            lines.append(f"{binary} (binary) {found.group(1) if found else 'unknown'}")
        except (OSError, subprocess.SubprocessError, ReplayError):
            lines.append(f"{binary} (binary) not found")
    lines += [f"torch {versions.get('torch', 'not installed')}", f"python {versions['python']}"]
    return lines


def _print_version(value: bool) -> None:
    if value:
        for line in version_lines():
            typer.echo(line)
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_print_version, is_eager=True, help="Print the versions and exit."
        ),
    ] = False,
) -> None:
    """Collision-risk studies on SUMO: simulate, sense, train, score, report."""


USER_ERRORS = (SightlineError,)
"""User-input errors of every package (they all derive from :class:`core.errors.SightlineError`)."""


def _click_exception_types() -> tuple[type[Exception], ...]:
    """ClickException classes: click's own and, for typer >= 0.25, typer's vendored copy."""
    types: list[type[Exception]] = [click.exceptions.ClickException]
    try:
        from typer._click.exceptions import ClickException as VendoredClickException

        types.append(VendoredClickException)
    except ImportError:
        pass
    return tuple(types)


CLICK_ERRORS = _click_exception_types()


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code. SIGTERM is handled like
    Ctrl-C (``KeyboardInterrupt``): the command stops, its worker pool is killed, exit code 130."""
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return _main(argv)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv: list[str] | None) -> int:
    try:
        result = app(args=argv, standalone_mode=False)
    except (click.exceptions.Exit, typer.Exit) as exc:
        return int(getattr(exc, "exit_code", 0))
    except (click.exceptions.Abort, typer.Abort, KeyboardInterrupt):
        print("error: interrupted", file=sys.stderr)
        return 130
    except CLICK_ERRORS as exc:
        message = _one_line(exc.format_message())  # type: ignore[attr-defined]
        if message:
            print(f"error: {message}", file=sys.stderr)
        return 2
    except USER_ERRORS as exc:
        print(f"error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except ValidationError as exc:
        print(f"error: {_one_line(format_validation_error(exc))}", file=sys.stderr)
        return 2
    code = int(result) if isinstance(result, int) else 0
    if code == 130:  # typer (non-standalone) returns Ctrl-C as exit code 130
        print("error: interrupted", file=sys.stderr)
    return code
