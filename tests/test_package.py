"""The one namespace: everything imports as ``sightline.<part>``, and files a user keeps beside a notebook
(``models.py``, ``core.py``, ...) do not change what ``import sightline`` loads."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import sightline

REPO = Path(__file__).resolve().parents[1]
PARTS = ("core", "cosim", "sensors", "models", "studies")


def test_user_files_named_like_the_parts_do_not_shadow_them(tmp_path: Path) -> None:
    for name in (*PARTS, "sumo_nets"):
        (tmp_path / f"{name}.py").write_text(f"raise SystemExit('the user file {name}.py was imported')\n")
    code = (
        "import sys, sightline, sightline.core.errors, sightline.studies.schema, sightline.models.config\n"
        "import sightline.sensors.geometry, sightline.cosim.config\n"
        "print(sightline.Study.__module__)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        f"{(*PARTS, 'sumo_nets')!r}))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    module, generic = proc.stdout.strip().splitlines()
    assert module == "sightline.studies.api"
    assert generic == "[]"  # no generic top-level module was loaded, the user's or ours


def test_every_part_is_a_subpackage_of_sightline() -> None:
    import importlib

    for part in PARTS:
        mod = importlib.import_module(f"sightline.{part}")
        assert Path(mod.__file__ or "").resolve().parent == REPO / part
    assert set(sightline.__all__) >= {"Study", "simulate", "load_results"}
    for name in sightline.__all__:
        assert getattr(sightline, name) is not None


def test_unknown_public_name_lists_the_valid_ones() -> None:
    import pytest

    with pytest.raises(AttributeError, match=r"public names: .*Study"):
        sightline.NoSuchThing  # noqa: B018


def test_one_sumo_release_simulates_replays_and_builds() -> None:
    """SUMO's Python packages and binaries are one release (pyproject pins them): the ``sumo`` binary
    that replays a run and the ``netconvert`` that builds the networks are the simulator behind libsumo."""
    import importlib.metadata
    import re

    from sightline.cosim.session import sumo_version
    from sightline.cosim.traci_replay import find_binary

    versions = {n: importlib.metadata.version(n) for n in ("eclipse-sumo", "libsumo", "sumolib", "traci")}
    assert len(set(versions.values())) == 1, versions
    (release,) = set(versions.values())
    assert sumo_version().endswith(release)
    for binary in ("sumo", "netconvert"):
        out = subprocess.run([find_binary(binary), "--version"], capture_output=True, text=True, check=True)
        found = re.search(rf"Eclipse SUMO {binary} (?:Version )?(\S+)", out.stdout)
        assert found and found.group(1) == release, (binary, out.stdout[:200])


def test_every_third_party_import_is_a_declared_dependency() -> None:
    """Regression: the CLI imported ``click``, which only the dev extras (import-linter, ray) pulled in,
    so ``sightline`` failed on a plain ``pip install``. Every top-level module the package imports is
    the standard library, the package itself, or a distribution ``pyproject.toml`` declares."""
    import ast
    import importlib.metadata
    import re
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    specs = [
        *project["dependencies"],
        *(d for extra in project["optional-dependencies"].values() for d in extra),
    ]
    declared = {re.split(r"[<>=!~\[; ]", s, maxsplit=1)[0].lower().replace("_", "-") for s in specs}
    providers = importlib.metadata.packages_distributions()
    missing = {}
    files = [REPO / "sightline" / "__init__.py", *(f for part in PARTS for f in (REPO / part).rglob("*.py"))]
    assert len(files) > 50
    for path in sorted(files):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for name in names:
                top = name.split(".")[0]
                if top in sys.stdlib_module_names or top in ("sightline", "__future__"):
                    continue
                dists = {d.lower().replace("_", "-") for d in providers.get(top, [])}
                if not dists & declared:
                    missing[top] = str(path.relative_to(REPO))
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"
