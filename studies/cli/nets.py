"""`sightline nets list|build|import-osm`: the shipped networks, reproducible cached netconvert builds and
networks from OpenStreetMap data."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from sightline.cosim.networks import NETS_ROOT, available_networks, build_network, resolve_network

nets = typer.Typer(
    help="Road networks (sumo_nets/ folders or any folder with the same files).", no_args_is_help=True
)


@nets.command("list")
def list_networks() -> None:
    """List the networks shipped in sumo_nets/ with their descriptions."""
    table = Table("name", "scale", "buildings", "description")
    from sightline.cosim.networks import load_footprints

    for name in available_networks():
        src = resolve_network(name)
        cells = (name, f"{src.meta.scale:g}", str(len(load_footprints(src.polygons))), src.meta.description)
        table.add_row(*(escape(c) for c in cells))  # text, not markup: "[crossing]" stays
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


@nets.command("import-osm")
def import_osm_cmd(
    osm_file: Annotated[Path, typer.Argument(help="OpenStreetMap XML (.osm or .osm.gz).")],
    name: Annotated[str, typer.Option("--name", help="Name of the new network (a name, not a path).")],
    bbox: Annotated[
        str | None, typer.Option("--bbox", help="west,south,east,north in degrees: keep the roads inside.")
    ] = None,
    scale: Annotated[float, typer.Option("--scale", help="Scale factor (0.1: QCar, 1/10).")] = 0.1,
    lanes: Annotated[
        int, typer.Option("--lanes", help="Lanes per direction on every road (0: as OSM tags them).")
    ] = 1,
    vclass: Annotated[
        list[str] | None,
        typer.Option("--vclass", help="SUMO vehicle classes whose roads are kept (default passenger)."),
    ] = None,
    out: Annotated[
        Path, typer.Option("--out", help="Folder the network folder is written into.")
    ] = NETS_ROOT,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing network folder.")] = False,
) -> None:
    """Build a network folder (plain sources, buildings, network.yaml) from OpenStreetMap data with
    netconvert and polyconvert, scaled to QCar size; it simulates and sweeps like a shipped one."""
    from sightline.cosim.osm_import import OsmImportOptions, import_osm, parse_bbox

    options = OsmImportOptions(
        bbox=parse_bbox(bbox) if bbox is not None else None,
        scale=scale,
        lanes=lanes if lanes > 0 else None,
        vclasses=tuple(vclass or ["passenger"]),
        force=force,
    )
    result = import_osm(osm_file, name, out, options)
    typer.echo(
        f"{name}: {result.folder} ({result.edges} edges, {result.buildings} buildings, "
        f"{result.lane_paths} lane paths, {result.conflicting_pairs} crossing or merging pairs)"
    )


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add the `nets` group."""
    app.add_typer(nets, name="nets")
