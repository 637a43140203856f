"""`sightline nets list|build`: the shipped networks and reproducible cached netconvert builds."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from cosim.networks import NETS_ROOT, available_networks, build_network, resolve_network

nets = typer.Typer(
    help="Road networks (sumo_nets/ folders or any folder with the same files).", no_args_is_help=True
)


@nets.command("list")
def list_networks() -> None:
    """List the networks shipped in sumo_nets/ with their descriptions."""
    table = Table("name", "scale", "buildings", "description")
    from cosim.networks import load_footprints

    for name in available_networks():
        src = resolve_network(name)
        table.add_row(
            name, f"{src.meta.scale:g}", str(len(load_footprints(src.polygons))), src.meta.description
        )
    Console().print(table)


@nets.command("build")
def build(
    names: Annotated[
        list[str] | None, typer.Argument(help="Network names or folders (default: all shipped).")
    ] = None,
    force: Annotated[bool, typer.Option(help="Rebuild even if the cached build is current.")] = False,
) -> None:
    """Build .net.xml files with netconvert (cached by a hash of the sources and options)."""
    for name in names or available_networks(NETS_ROOT):
        src = resolve_network(name)
        path = build_network(src, force=force)
        typer.echo(f"{src.name}: {path}")


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add the `nets` group."""
    app.add_typer(nets, name="nets")
