"""The one writer (core/writing.py): atomic writes, and no module writing a file any other way."""

from __future__ import annotations

import ast
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from sightline.core import outputs, writing
from sightline.core.writing import atomic_path, atomic_write_bytes, atomic_write_text

REPO = Path(__file__).resolve().parents[1]
PACKAGE_FOLDERS = ("sightline", "core", "cosim", "models", "sensors", "studies")
"""The package's sources: ``sightline/`` holds the root, the others are its sub-packages' folders."""


def _count_fsyncs(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    calls: list[int] = []
    real = os.fsync

    def counting(fd: int) -> None:
        calls.append(fd)
        real(fd)

    monkeypatch.setattr(writing.os, "fsync", counting)
    return calls


def test_bytes_and_text_land_whole_with_nothing_left_behind(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fsyncs = _count_fsyncs(monkeypatch)
    atomic_write_bytes(tmp_path / "a.bin", b"\x00\x01old")
    atomic_write_bytes(tmp_path / "a.bin", b"\x00\x01new")
    atomic_write_text(tmp_path / "sub" / "b.txt", "päth\nline\n")  # the folder is created
    assert (tmp_path / "a.bin").read_bytes() == b"\x00\x01new"
    assert (tmp_path / "sub" / "b.txt").read_bytes() == "päth\nline\n".encode()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "sub"]
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["b.txt"]
    assert len(fsyncs) == 6  # each write: the file, then its folder


def test_atomic_path_renames_on_success(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fsyncs = _count_fsyncs(monkeypatch)
    dest = tmp_path / "model.pt"
    with atomic_path(dest) as tmp:
        assert tmp.name == dest.name and tmp.parent.parent == tmp_path  # own name, private folder beside
        assert tmp.exists() and tmp.stat().st_size == 0  # created exclusively, empty
        assert tmp.parent.stat().st_mode & 0o777 == 0o700
        assert not dest.exists()  # nothing at the destination until the block ends
        tmp.write_bytes(b"weights")
    assert dest.read_bytes() == b"weights"
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]
    assert len(fsyncs) == 2


@pytest.mark.parametrize("use_path", [True, False])
def test_failure_keeps_the_old_file_and_no_temporary(tmp_path: Path, use_path: bool) -> None:
    dest = tmp_path / "t.json"
    dest.write_bytes(b"old")

    class BoomError(Exception):
        pass

    with pytest.raises(BoomError):
        if use_path:
            with atomic_path(dest) as tmp:
                tmp.write_bytes(b"half")
                raise BoomError
        else:
            real = Path.write_bytes

            def failing_write(self: Path, data: bytes) -> int:
                real(self, data[:2])  # a write that dies half-way
                raise BoomError

            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(writing.Path, "write_bytes", failing_write)
                atomic_write_bytes(dest, b"new content")
    assert dest.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["t.json"]


def test_failed_rename_leaves_no_temporary(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def no_replace(src: object, dst: object) -> None:
        raise OSError("disk gone")

    monkeypatch.setattr(writing.os, "replace", no_replace)
    with pytest.raises(OSError, match="disk gone"):
        atomic_write_text(tmp_path / "x.txt", "x")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("dangling", [False, True])
def test_a_symlink_at_the_destination_is_replaced_never_written_through(
    tmp_path: Path, dangling: bool
) -> None:
    """The rename replaces the link itself; what it points to stays as it was (or absent). Whether a
    link may be replaced at all is the output check's to decide (``core.outputs``, ``--force``)."""
    victim = tmp_path / "victim.txt"
    if not dangling:
        victim.write_text("precious")
    link = tmp_path / "out.txt"
    link.symlink_to(victim)
    atomic_write_text(link, "new")
    assert not link.is_symlink() and link.read_text() == "new"
    assert (victim.read_text() == "precious") if not dangling else not victim.exists()


def test_written_files_get_the_users_umask(tmp_path: Path) -> None:
    old = os.umask(0o027)
    outputs._umask.cache_clear()
    try:
        atomic_write_bytes(tmp_path / "a", b"a")
        with atomic_path(tmp_path / "b") as tmp:
            tmp.write_bytes(b"b")
    finally:
        os.umask(old)
        outputs._umask.cache_clear()
    assert (tmp_path / "a").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "b").stat().st_mode & 0o777 == 0o640


def test_torch_archive_stays_byte_identical(tmp_path: Path) -> None:
    """torch records the file's name in its archive: the temporary file carries the destination's."""
    torch = pytest.importorskip("torch")
    state = {"w": torch.arange(4.0)}
    torch.save(state, tmp_path / "plain.pt")
    (tmp_path / "sub").mkdir()
    with atomic_path(tmp_path / "sub" / "plain.pt") as tmp:
        torch.save(state, tmp)
    assert (tmp_path / "sub" / "plain.pt").read_bytes() == (tmp_path / "plain.pt").read_bytes()


# ---------------------------------------------------------------- the source scan

WRITING_MODULE = "core/writing.py"

ALLOWED: dict[tuple[str, str], str] = {
    ("studies/storage.py", "os.open"): "the study folder's .lock, opened O_NOFOLLOW only to hold an flock "
    "(nothing is written to it; it must stay the same file for the lock to work, so it cannot be renamed "
    "over)",
    ("cosim/session.py", "tempfile.mkstemp"): "the name of libsumo's saveState file: private scratch "
    "that SUMO writes and reads back within one session and that is deleted at close; not an output",
    ("models/streamed.py", "open"): "the streamed fit's window file: private scratch in the fit's own "
    "temporary folder, written once, read back batch by batch within that fit and deleted with the folder; "
    "not an output",
    ("studies/examples/tiny_study.py", "savefig"): "the example notebook is user code, not the library: it "
    "saves its own figure the way a user's notebook would",
}
"""(module, call) -> why it may write outside :mod:`core.writing`."""

PATH_METHODS = {"write_text", "write_bytes", "touch", "savefig", "imwrite", "VideoWriter"}
"""Calls that write a file whatever their arguments."""
TABLE_METHODS = {"to_parquet", "to_csv", "to_json", "to_feather", "to_pickle", "to_excel", "to_hdf"}
"""pandas writers: a file when given a path (without one they return the content)."""
SHUTIL = {"copy", "copy2", "copyfile", "copytree", "move"}
NUMPY = {"save", "savez", "savez_compressed", "savetxt"}


def _dotted(node: ast.AST) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    return "?"


def _mode(call: ast.Call, position: int) -> str | None:
    """The call's mode argument if it is a literal; "?" if it is not; None if there is none."""
    arg = next((k.value for k in call.keywords if k.arg == "mode"), None)
    if arg is None and len(call.args) > position:
        arg = call.args[position]
    if arg is None:
        return None
    return arg.value if isinstance(arg, ast.Constant) and isinstance(arg.value, str) else "?"


def _write_kind(call: ast.Call) -> str | None:
    """What file-writing call ``call`` is (a short name), or None if it writes no file."""
    func = call.func
    name = _dotted(func)
    attr = func.attr if isinstance(func, ast.Attribute) else name
    if attr in PATH_METHODS:
        return attr
    if attr in TABLE_METHODS and (call.args or any(k.arg in ("path", "path_or_buf") for k in call.keywords)):
        return attr
    if name in ("open", "io.open", "os.fdopen"):
        mode = _mode(call, 1) or "r"
        return name if set(mode) & set("wax+?") else None
    if isinstance(func, ast.Attribute) and attr == "open" and name != "os.open":  # Path.open(mode)
        mode = _mode(call, 0)  # other objects' open(...) (a scorer's) take no literal mode: not files
        literal = mode is not None and (mode != "?" or any(k.arg == "mode" for k in call.keywords))
        return "Path.open" if literal and set(mode or "") & set("wax+?") else None
    if name == "os.open":
        flags = {_dotted(n) for n in ast.walk(call.args[1])} if len(call.args) > 1 else set()
        return name if flags & {"os.O_WRONLY", "os.O_RDWR", "os.O_CREAT", "os.O_APPEND"} else None
    if name in ("tempfile.mkstemp", "tempfile.NamedTemporaryFile", "tempfile.TemporaryFile"):
        return name
    if name in ("torch.save", *(f"np.{n}" for n in NUMPY), *(f"numpy.{n}" for n in NUMPY)):
        return name
    if name in (f"shutil.{n}" for n in SHUTIL):
        return name
    if attr == "save" and call.args:  # Pillow's Image.save(path), a model's save(path)
        return "save"
    if attr == "write" and (
        any(k.arg == "xml_declaration" for k in call.keywords)
        or (isinstance(func, ast.Attribute) and "ElementTree" in _dotted(getattr(func.value, "func", func)))
    ):
        return "ElementTree.write"
    if attr == "tofile":
        return attr
    return None


class _Scan(ast.NodeVisitor):
    """File-writing calls, except those on a path from an enclosing ``with atomic_path(...) as p``."""

    def __init__(self) -> None:
        self.bound: list[set[str]] = []
        self.found: list[tuple[int, str]] = []

    def visit_With(self, node: ast.With) -> None:
        names = {
            item.optional_vars.id
            for item in node.items
            if isinstance(item.context_expr, ast.Call)
            and _dotted(item.context_expr.func).endswith("atomic_path")
            and isinstance(item.optional_vars, ast.Name)
        }
        for item in node.items:
            self.visit(item)
        self.bound.append(names)
        for stmt in node.body:
            self.visit(stmt)
        self.bound.pop()

    def visit_Call(self, node: ast.Call) -> None:
        kind = _write_kind(node)
        if kind is not None:
            allowed = set().union(*self.bound) if self.bound else set()
            used = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
            if not used & allowed:
                self.found.append((node.lineno, kind))
        self.generic_visit(node)


def _modules() -> Iterator[tuple[str, Path]]:
    for folder in PACKAGE_FOLDERS:
        for path in sorted((REPO / folder).rglob("*.py")):
            yield path.relative_to(REPO).as_posix(), path


def _writes(source: str) -> list[tuple[int, str]]:
    scan = _Scan()
    scan.visit(ast.parse(source))
    return scan.found


def test_the_scan_sees_the_ways_to_write_a_file() -> None:
    caught = """
import json, shutil, torch, numpy as np, xml.etree.ElementTree as ET
p.write_text("x")
p.write_bytes(b"x")
open(p, "w")
open(p, mode="ab")
with open(p, "wb") as fh:
    json.dump({}, fh)
p.open("w")
df.to_parquet(p, index=False)
df.to_csv(path_or_buf=p)
fig.savefig(p)
torch.save(state, p)
np.save(p, a)
img.save(p, save_all=True)
cv2.VideoWriter(str(p), 1, 2.0, (3, 4))
cv2.imwrite(str(p), img)
ET.ElementTree(root).write(p, encoding="UTF-8", xml_declaration=True)
shutil.copyfile(a, p)
with atomic_path(q) as tmp:
    p.write_text("not the temporary path")
"""
    assert [kind for _, kind in _writes(caught)] == [
        "write_text",
        "write_bytes",
        "open",
        "open",
        "open",
        "Path.open",
        "to_parquet",
        "to_csv",
        "savefig",
        "torch.save",
        "np.save",
        "save",
        "VideoWriter",
        "imwrite",
        "ElementTree.write",
        "shutil.copyfile",
        "write_text",
    ]
    fine = """
text = p.read_text()
open(p)
open(p, "r")
p.open()
csv = df.to_csv(index=False)
data = df.to_parquet()
with atomic_path(p) as tmp:
    df.to_parquet(tmp, index=False)
    fig.savefig(tmp, dpi=110)
    cv2.imwrite(str(tmp), img)
    torch.save(state, tmp)
"""
    assert _writes(fine) == []


def test_only_the_one_writer_writes_files() -> None:
    found = []
    used = set()
    for name, path in _modules():
        if name == WRITING_MODULE:
            continue
        for line, kind in _writes(path.read_text()):
            if (name, kind) in ALLOWED:
                used.add((name, kind))
            else:
                found.append(f"{name}:{line}: {kind}")
    assert not found, "write files through sightline.core.writing:\n" + "\n".join(found)
    assert used == set(ALLOWED), f"stale allow-list entries: {set(ALLOWED) - used}"


def test_the_scan_covers_the_package() -> None:
    names = {name for name, _ in _modules()}
    assert {WRITING_MODULE, "models/artifact.py", "studies/report/build.py", "sensors/render.py"} <= names
    assert "sightline/__init__.py" in names
