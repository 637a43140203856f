"""Hostile outputs (issue 29, "one way to write", "outputs are checked before work"): every command that
writes refuses, with one ``error:`` line and before any work, an output path that is a symlink (dangling
or to a victim file or folder) unless ``--force``, a file where a folder is expected (or the reverse), a
pipe, a place under a file, or a folder the user cannot write; with ``--force`` a symlink is replaced,
never followed. A ``.lock`` planted in a study folder is refused. The kernels import in a read-only
install without a writable home (numba's cache goes to a per-user folder, or is off)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from sightline.core import kernel_cache
from sightline.core.outputs import OutputError, check_output_dir, check_output_file
from sightline.studies.cli import main
from sightline.studies.storage import LOCK_FILE, StudyDir
from tests.hostile import digest, refuses
from tests.synthetic import WHOLE_FIT, write_synthetic_folder

REPO = Path(__file__).resolve().parents[1]
NO_CROSSING = ["--set", "scenario.encounters=[crossing]"]
"""Crossings asked of ``straight`` (one road): an input error found after the output check."""
FAST = ["--set", "model.hidden=8", "--set", "train.epochs=2", *(a for s in WHOLE_FIT for a in ("--set", s))]

Argv = Callable[[Path, Path], list[str]]
"""(input folder, output path) -> the command line."""

FILE_COMMANDS: dict[str, Argv] = {
    "score": lambda d, o: ["score", "--model", d / "model", "--data", d / "data", "--out", o],
    "evaluate": lambda d, o: ["evaluate", "--model", d / "model", "--data", d / "data", "--json", o],
    "render": lambda d, o: ["render", d / "data", "--run-id", "0", "--out", o],
    "study init": lambda d, o: ["study", "init", o],
    "bench simulate": lambda d, o: ["bench", "simulate", "--runs", "1", "--json", o],
    "bench sensors": lambda d, o: ["bench", "sensors", "--runs", "1", "--json", o],
    "bench scoring": lambda d, o: ["bench", "scoring", "--tracks", "2", "--json", o],
}
"""Commands whose output is a file."""

FOLDER_COMMANDS: dict[str, Argv] = {
    "simulate": lambda d, o: ["simulate", "-n", "cross4", "--runs", "1", "--out", o],
    "export-sumo": lambda d, o: ["export-sumo", d / "data", "--run-id", "0", "--out", o],
    "replay": lambda d, o: ["replay", d / "export", "--out", o],
    "train": lambda d, o: ["train", "--data", d / "data", "--out", o],
    "study run": lambda d, o: ["study", "run", "quickstart", "--out", o, "--no-progress"],
    "nets import-osm": lambda d, o: [
        "nets",
        "import-osm",
        d / "empty.osm",
        "--name",
        o.name,
        "--out",
        o.parent,
    ],
}
"""Commands whose output is a folder (``nets import-osm``: the network folder ``--out/--name``)."""


def _victim(tmp_path: Path) -> Path:
    victim = tmp_path / "victim"
    (victim / "sub").mkdir(parents=True)
    (victim / "file.txt").write_text("precious\n")
    (victim / "sub" / "more.txt").write_text("also precious\n")
    return victim


def _inputs(tmp_path: Path) -> Path:
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "empty.osm").write_text('<osm version="0.6"></osm>\n')
    return tmp_path / "in"


def _out(tmp_path: Path, name: str) -> Path:
    """An output path in a folder of its own (``nets import-osm`` writes ``--out/--name``)."""
    (tmp_path / "outs").mkdir(exist_ok=True)
    return tmp_path / "outs" / name


def _file_out(name: str, tmp_path: Path) -> Path:
    return _out(tmp_path, "out.png" if name == "render" else "out.json")


ALL = sorted([(n, "file") for n in FILE_COMMANDS] + [(n, "folder") for n in FOLDER_COMMANDS])


def _argv(name: str, tmp_path: Path, out: Path) -> list[str]:
    table = FILE_COMMANDS if name in FILE_COMMANDS else FOLDER_COMMANDS
    return [str(a) for a in table[name](_inputs(tmp_path), out)]


# ---------------------------------------------------------------- symlinks at the output


@pytest.mark.parametrize(("name", "kind"), ALL)
def test_a_dangling_symlink_is_refused_and_nothing_is_created_where_it_points(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, kind: str
) -> None:
    victim = _victim(tmp_path)
    out = _file_out(name, tmp_path) if kind == "file" else _out(tmp_path, "out")
    out.symlink_to(victim / "new")
    line = refuses(_argv(name, tmp_path, out), capsys, victims=(victim,), contains=(str(out), "symlink"))
    assert "dangling" in line and "--force" in line
    assert out.is_symlink() and not (victim / "new").exists()


@pytest.mark.parametrize(("name", "kind"), ALL)
def test_a_symlink_to_a_victim_is_refused_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, kind: str
) -> None:
    victim = _victim(tmp_path)
    out = _file_out(name, tmp_path) if kind == "file" else _out(tmp_path, "out")
    out.symlink_to(victim / "file.txt" if kind == "file" else victim)
    line = refuses(_argv(name, tmp_path, out), capsys, victims=(victim,), contains=(str(out), "symlink"))
    assert "--force" in line
    assert out.is_symlink()


# ---------------------------------------------------------------- the wrong kind of thing at the output


@pytest.mark.parametrize(("name", "kind"), ALL)
@pytest.mark.parametrize("force", [False, True])
def test_a_file_where_a_folder_is_expected_or_the_reverse(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, kind: str, force: bool
) -> None:
    out = _file_out(name, tmp_path) if kind == "file" else _out(tmp_path, "out")
    if kind == "file":
        (out / "inside").mkdir(parents=True)
        expected = "is a folder"
    else:
        out.write_text("a file\n")
        expected = "not a folder"
    argv = _argv(name, tmp_path, out) + (["--force"] if force else [])
    refuses(argv, capsys, victims=(out,), contains=(str(out), expected))


@pytest.mark.parametrize("name", sorted(FILE_COMMANDS))
def test_a_pipe_is_never_replaced(tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str) -> None:
    """A named pipe (or a device such as /dev/null) at the output: refused even with --force, where
    the rename would have replaced it."""
    out = _file_out(name, tmp_path)
    os.mkfifo(out)
    refuses([*_argv(name, tmp_path, out), "--force"], capsys, contains=(str(out), "named pipe"))
    assert out.is_fifo()


@pytest.mark.parametrize(("name", "kind"), ALL)
def test_an_output_under_a_file_or_a_dangling_link(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, kind: str
) -> None:
    victim = _victim(tmp_path)
    blocker = _out(tmp_path, "blocker")
    if kind == "file":
        blocker.write_text("a file\n")
        out, expected = blocker / "deeper" / "out.json", "not a folder"
        if name == "render":
            out = out.with_suffix(".png")
    else:
        blocker.symlink_to(victim / "gone")
        out, expected = blocker / "deeper" / "out", "dangling symlink"
    if name == "nets import-osm":
        out = blocker / "net"  # --out is the blocker itself
    refuses(_argv(name, tmp_path, out), capsys, victims=(victim, blocker), contains=(str(blocker), expected))


# ---------------------------------------------------------------- --force replaces the link itself


@pytest.fixture(scope="module")
def model_and_data(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A tiny trained model folder and a synthetic data folder (no SUMO)."""
    root = tmp_path_factory.mktemp("md")
    data = write_synthetic_folder(root / "data", n_runs=20, seed=6, n_frames=25)
    model = root / "model"
    code = main(["train", "--data", str(data), "--out", str(model), "--folds", "2", "--model", "gru", *FAST])
    assert code == 0
    return model, data


@pytest.mark.parametrize("name", ["score", "evaluate", "study init"])
def test_force_replaces_a_symlinked_output_file_and_leaves_its_target(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], model_and_data: tuple[Path, Path], name: str
) -> None:
    model, data = model_and_data
    victim = _victim(tmp_path)
    out = tmp_path / ("scores.parquet" if name == "score" else "out.json")
    if name == "study init":
        out = tmp_path / "study.yaml"
    out.symlink_to(victim / "file.txt")
    before = digest(victim)
    argv = {
        "score": ["score", "--model", model, "--data", data, "--out", out],
        "evaluate": ["evaluate", "--model", model, "--data", data, "--json", out],
        "study init": ["study", "init", out, "-n", "tjunction"],
    }[name]
    assert main([str(a) for a in argv] + ["--force"]) == 0, capsys.readouterr().err
    assert not out.is_symlink() and out.is_file() and out.stat().st_size > 0
    assert digest(victim) == before


def test_force_replaces_a_symlinked_model_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], model_and_data: tuple[Path, Path]
) -> None:
    _, data = model_and_data
    victim = _victim(tmp_path)
    out = tmp_path / "model"
    out.symlink_to(victim)
    before = digest(victim)
    argv = ["train", "--data", str(data), "--out", str(out), "--folds", "2", *FAST, "--force"]
    assert main(argv) == 0, capsys.readouterr().err
    assert not out.is_symlink() and (out / "config.json").is_file()
    assert digest(victim) == before


@pytest.mark.parametrize("name", ["simulate", "study run", "nets import-osm"])
def test_force_removes_a_symlinked_output_folder_never_writing_through_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    """With --force the link goes (the folder the command creates takes its place); the commands stop
    at a later input error, before any simulation, and nothing lands in the folder it pointed to."""
    victim = _victim(tmp_path)
    inputs = _inputs(tmp_path)
    out = _out(tmp_path, "out")
    out.symlink_to(victim)
    study = tmp_path / "straight.yaml"
    study.write_text("name: s\nnetworks: [straight]\nruns: 2\nscenario: {encounters: [crossing]}\n")
    argv = {
        "simulate": ["simulate", "-n", "straight", "--runs", "1", "--out", out, "--no-sensors", *NO_CROSSING],
        "study run": ["study", "run", study, "--out", out, "--no-progress"],
        "nets import-osm": ["nets", "import-osm", inputs / "empty.osm", "--name", "out", "--out", out.parent],
    }[name]
    refuses([str(a) for a in argv] + ["--force"], capsys, victims=(victim,))
    assert not os.path.lexists(out) or (out.is_dir() and not out.is_symlink())


def test_force_keeps_refusing_a_file_in_place_of_a_network_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`nets import-osm --force` over a file used to fail after netconvert; now before it."""
    inputs = _inputs(tmp_path)
    (tmp_path / "nets").mkdir()
    (tmp_path / "nets" / "mine").write_text("not a network\n")
    argv = [
        "nets",
        "import-osm",
        inputs / "empty.osm",
        "--name",
        "mine",
        "--out",
        tmp_path / "nets",
        "--force",
    ]
    refuses([str(a) for a in argv], capsys, victims=(tmp_path / "nets",), contains=("not a folder",))


# ---------------------------------------------------------------- the study folder's .lock


def _study_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "study"
    folder.mkdir()
    return folder


@pytest.mark.parametrize("target", ["victim", "dangling"])
def test_a_planted_lock_symlink_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], target: str
) -> None:
    victim = _victim(tmp_path)
    folder = _study_folder(tmp_path)
    (folder / LOCK_FILE).symlink_to(victim / ("file.txt" if target == "victim" else "planted"))
    argv = ["study", "run", "quickstart", "--out", str(folder), "--no-progress"]
    refuses(argv, capsys, victims=(victim, folder), contains=(LOCK_FILE, "symlink"))


def test_a_lock_that_is_a_folder_is_refused_even_with_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = _study_folder(tmp_path)
    (folder / LOCK_FILE / "x").mkdir(parents=True)
    argv = ["study", "run", "quickstart", "--out", str(folder), "--no-progress", "--force"]
    refuses(argv, capsys, victims=(folder,), contains=(LOCK_FILE, "not a file"))


def test_the_lock_is_opened_without_following_a_link(tmp_path: Path) -> None:
    """A link planted between the check and the open (a race) is refused by the open itself; with
    ``force`` a planted link is replaced by a plain lock file and its target is left alone."""
    victim = _victim(tmp_path)
    store = StudyDir(_study_folder(tmp_path))
    (store.root / LOCK_FILE).symlink_to(victim / "file.txt")
    before = digest(victim)
    store.check_lock = lambda force=False: None  # type: ignore[method-assign]  # the race: check passed
    with pytest.raises(OutputError, match="is a symlink"), store.locked():
        pass
    del store.check_lock
    with store.locked(force=True):
        assert (store.root / LOCK_FILE).is_file() and not (store.root / LOCK_FILE).is_symlink()
    with store.locked():  # the lock file stays, and opens again
        pass
    assert digest(victim) == before


def test_study_run_out_a_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "study"
    out.write_text("x")
    refuses(
        ["study", "run", "quickstart", "--out", str(out)], capsys, victims=(out,), contains=("not a folder",)
    )


# ---------------------------------------------------------------- folders the user cannot write


def _without_override() -> list[str] | None:
    """The prefix that runs a command without the power to ignore file permissions: none for a plain
    user; ``setpriv`` dropping ``CAP_DAC_OVERRIDE`` for root; None where that is not possible."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        return None
    prefix = [setpriv, "--bounding-set=-dac_override,-dac_read_search,-fowner"]
    probe = subprocess.run([*prefix, "true"], capture_output=True, check=False)
    return prefix if probe.returncode == 0 else None


UNWRITABLE = ["score", "render", "bench scoring", "simulate", "train", "study run", "nets import-osm"]


@pytest.mark.parametrize("name", UNWRITABLE)
def test_an_unwritable_folder_is_refused_before_any_work(tmp_path: Path, name: str) -> None:
    prefix = _without_override()
    if prefix is None:
        pytest.skip("running as root without setpriv: permissions cannot be enforced")
    locked = tmp_path / "locked"
    locked.mkdir()
    out = locked / ("out.png" if name == "render" else "out.json" if name in FILE_COMMANDS else "out")
    argv = _argv(name, tmp_path, out)
    before = digest(locked)
    locked.chmod(0o555)
    code = "import sys; from sightline.studies.cli import main; sys.exit(main(sys.argv[1:]))"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    try:
        proc = subprocess.run(
            [*prefix, sys.executable, "-c", code, *argv], capture_output=True, text=True, env=env, check=False
        )
    finally:
        locked.chmod(0o755)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in proc.stderr, lines
    assert "not writable" in lines[0] and str(locked) in lines[0]
    assert digest(locked) == before


# ---------------------------------------------------------------- the checks themselves


def test_the_checks_look_at_the_link_not_through_it(tmp_path: Path) -> None:
    victim = _victim(tmp_path)
    link = tmp_path / "link"
    link.symlink_to(victim)
    with pytest.raises(OutputError, match="is a symlink to"):
        check_output_dir(link, force=False, keep_files=True)
    with pytest.raises(OutputError, match="is a symlink to"):
        check_output_file(link, force=False)
    assert check_output_file(link, force=True) == link and link.is_symlink()  # the writer replaces it
    assert check_output_dir(link, force=True) == link and not os.path.lexists(link)  # removed here
    assert digest(victim) == digest(_victim(tmp_path / "again"))


# ---------------------------------------------------------------- numba's cache


def test_the_cache_folder_is_per_user_or_none(tmp_path: Path) -> None:
    cache = tmp_path / "xdg"
    assert kernel_cache.numba_cache_dir({"XDG_CACHE_HOME": str(cache), "HOME": "/x"}) == (
        cache / "sightline" / "numba"
    )
    home = tmp_path / "home"
    home.mkdir()
    assert kernel_cache.numba_cache_dir({"XDG_CACHE_HOME": "relative", "HOME": str(home)}) == (
        home / ".cache" / "sightline" / "numba"
    )
    (tmp_path / "afile").write_text("x")
    assert kernel_cache.numba_cache_dir({"HOME": str(tmp_path / "afile")}) is None  # under a file
    assert kernel_cache.numba_cache_dir({"HOME": "relative/home"}) is None
    assert not (cache.exists() or (home / ".cache").exists())  # looked at, nothing created
    env = {"HOME": str(home)}
    assert kernel_cache.configure_numba_cache(env) is True
    assert env[kernel_cache.CACHE_ENV] == str(home / ".cache" / "sightline" / "numba")
    mine = {"HOME": str(home), kernel_cache.CACHE_ENV: "/my/cache"}
    assert kernel_cache.configure_numba_cache(mine) is True and mine[kernel_cache.CACHE_ENV] == "/my/cache"
    assert kernel_cache.configure_numba_cache({"HOME": "relative"}) is False


def _read_only_copy(tmp_path: Path) -> Path:
    """The package copied and made read-only (a read-only install)."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc")
    for part in ("sightline", "core", "cosim", "sensors", "models", "studies"):
        shutil.copytree(REPO / part, pkg / part, symlinks=True, ignore=ignore)
    for path in [pkg, *pkg.rglob("*")]:
        if not path.is_symlink():
            path.chmod(path.stat().st_mode & ~0o222)
    return pkg


@pytest.mark.parametrize("home", ["read-only", "writable"])
def test_a_read_only_install_imports_without_a_writable_home(tmp_path: Path, home: str) -> None:
    """Before: numba found no folder to cache in and every command failed at import."""
    prefix = _without_override()
    if prefix is None:
        pytest.skip("running as root without setpriv: a read-only install cannot be made")
    pkg = _read_only_copy(tmp_path)
    home_dir = tmp_path / "home"
    home_dir.mkdir(mode=0o555 if home == "read-only" else 0o755)
    code = (
        "import os, sys, numpy as np, sightline.sensors.kernels, sightline.cosim.driver as d\n"
        "from sightline.studies.cli import main\n"
        "assert d._first_step_at(0.5, 0, 100, 0.1) == 5\n"
        "print(os.environ.get('NUMBA_CACHE_DIR'))\n"
        "sys.exit(main(['--help']))\n"
    )
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(home_dir), "PYTHONPATH": str(pkg)}
    try:
        proc = subprocess.run(
            [*prefix, sys.executable, "-c", code],
            capture_output=True,
            text=True,
            env=env,
            cwd=pkg,
            check=False,
        )
    finally:
        for path in [pkg, *pkg.rglob("*")]:
            if not path.is_symlink():
                path.chmod(path.stat().st_mode | 0o200)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Usage" in proc.stdout
    cache = home_dir / ".cache" / "sightline" / "numba"
    if home == "read-only":
        assert proc.stdout.splitlines()[0] == "None"  # compiled, not cached
    else:
        assert proc.stdout.splitlines()[0] == str(cache)
        assert list(cache.rglob("*.nbi")), "the kernel was cached in the per-user folder"
    assert not list(pkg.rglob("*.nbi"))


@pytest.mark.parametrize(
    ("extra", "contains"),
    [
        (["--sizes", "1000,abc"], ("--sizes", "comma-separated")),
        (["--sizes", ""], ("--sizes",)),
        (["--sizes", "4,1000"], ("--sizes", "at least 20")),
        (["--sizes", "-5"], ("--sizes",)),
        (["--keep", "{held}"], ("--keep", "holds files")),
        (["--keep", "{file}"], ("--keep", "not a folder")),
        (["--json", "{file}"], ("--json",)),
        (["--json", "{held}"], ("--json", "folder")),
    ],
)
def test_bench_scale_refuses_bad_options_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], contains: tuple[str, ...]
) -> None:
    """`sightline bench scale`: bad sizes, a --keep folder that is not new or empty and a --json that
    exists (without --force) or is a folder are refused at once, nothing run or written."""
    held = tmp_path / "held"
    held.mkdir()
    (held / "x.txt").write_text("keep me")
    file = tmp_path / "figures.json"
    file.write_text("{}")
    argv = ["bench", "scale", *(a.format(held=held, file=file) for a in extra)]
    refuses(argv, capsys, victims=(tmp_path,), contains=contains)
