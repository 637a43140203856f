"""A study on a real Ray cluster of two nodes, the worker node unable to see the study folder or the repo;
and the pieces that carry folders as values (:mod:`core.bundles`, :mod:`studies.remote`, a network
as a :class:`cosim.networks.NetworkBundle`), which run without Ray.

The head (``ray start --head --num-cpus 0``) runs no task, so every task runs on the worker node
(``ray start --address ... --num-cpus 1``). That node is started in its own mount namespace
(``unshare --mount``; without root, ``unshare --user --map-root-user --mount``) where an empty tmpfs
covers the folder that holds the study folders and another covers the repo checkout (a virtual
environment inside the checkout is bound back in its place); it imports the package from a copy on
``PYTHONPATH`` that has no ``sumo_nets/``, so the network, the chunks, the training folder and the
model folders can only reach it through Ray, and its results only come back the same way. The
summary must be byte-identical to the local pool's. Then the worker node's raylet is killed while it
runs a task and a fresh node joins: the study finishes (Ray retries the lost tasks) or ``--resume``
finishes it, with the same summary. Each process is stopped by the pid the test started it with (and
the pids of what it started); ``ray stop`` is never used, as it would stop other sessions' Ray.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from sightline.core import bundles
from sightline.core.bundles import read_folder, write_files
from sightline.core.outputs import OutputError
from sightline.cosim.networks import load_network, materialize_network, network_bundle, resolve_network
from sightline.studies.cli import main
from sightline.studies.remote import COMMIT_LAST, Staged, run_staged

REPO = Path(__file__).resolve().parents[1]
PACKAGE = Path(__file__).resolve().parents[1] / "sightline"

STUDY = """\
name: cluster
seed: 5
networks: [cross4]
runs: 4
model:
  kinds: [lstm]
  train_runs: 4
  config: {model: {hidden: 8}, train: {epochs: 1, val_share: 0}, eval: {operating_point: fixed}}
evaluation: {twins: false, bootstrap: 10}
execution: {workers: 2, chunk_runs: 2}
sweep: {grid: {v2v.penetration: [0.0, 1.0]}}
"""

HEAD_ENV = {
    "RAY_health_check_initial_delay_ms": "1000",
    "RAY_health_check_period_ms": "1000",
    "RAY_health_check_timeout_ms": "1000",
    "RAY_health_check_failure_threshold": "3",
}
"""The head declares a silent node dead within seconds (Ray's default waits about half a minute)."""


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _stat(pid: int) -> tuple[int, int] | None:
    """(parent pid, start time in ticks) of ``pid``, or None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    return int(fields[1]), int(fields[19])


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


@dataclass
class _Node:
    """A ``ray start --block`` process this test started, and every process seen below it."""

    proc: subprocess.Popen[bytes]
    log: Path
    seen: dict[int, int] = field(default_factory=dict)
    """pid -> start time of each descendant seen (a pid reused by another process is left alone)."""

    def descendants(self) -> list[int]:
        children: dict[int, list[int]] = {}
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit() and (st := _stat(int(entry.name))) is not None:
                children.setdefault(st[0], []).append(int(entry.name))
        found, todo = [], [self.proc.pid]
        while todo:
            for child in children.get(todo.pop(), []):
                found.append(child)
                todo.append(child)
                if (st := _stat(child)) is not None:
                    self.seen.setdefault(child, st[1])
        return found

    def raylet(self) -> int | None:
        return next((p for p in self.descendants() if "/raylet" in _cmdline(p).split(" ")[0]), None)

    def busy(self) -> bool:
        """Whether one of the node's workers is running a task (Ray names it ``ray::<function>``)."""
        return any(
            _cmdline(p).startswith("ray::") and not _cmdline(p).startswith("ray::IDLE")
            for p in self.descendants()
        )

    def stop(self) -> None:
        """SIGKILL the node's process group and every descendant seen, by pid."""
        self.descendants()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        for pid, started in self.seen.items():
            st = _stat(pid)
            if st is not None and st[1] == started:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        self.proc.wait()

    def text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def tail(self) -> str:
        return self.text()[-3000:]


def _namespace_prefix(probe: Path) -> list[str] | None:
    """The ``unshare`` command that gives a process its own mount namespace where it may mount a
    tmpfs (root: ``--mount``; else a user namespace too), or None where neither works here."""
    if shutil.which("unshare") is None or not sys.platform.startswith("linux"):
        return None
    for prefix in (
        ["unshare", "--mount", "--propagation", "private"],
        ["unshare", "--user", "--map-root-user", "--mount"],
    ):
        cmd = [*prefix, "sh", "-c", f"mount -t tmpfs probe {shlex.quote(str(probe))}"]
        if subprocess.run(cmd, capture_output=True, check=False).returncode == 0:
            return prefix
    return None


class _Cluster:
    """A head node and worker nodes on this machine, all on 127.0.0.1, with one Ray temp folder."""

    def __init__(self, base: Path, hidden: Path, prefix: list[str]) -> None:
        self.base = base
        self.hidden = hidden
        self.prefix = prefix
        self.port = _free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.ray_tmp = Path(tempfile.mkdtemp(prefix="slr", dir="/tmp"))  # short: socket paths are bounded
        self.nodes: list[_Node] = []
        self.package = base / "pkg"
        shutil.copytree(
            PACKAGE, self.package / "sightline", ignore=shutil.ignore_patterns("sumo_nets", "__pycache__")
        )
        self.node_tmp = base / "node-tmp"
        self.node_tmp.mkdir()

    def _ports(self) -> list[str]:
        return [
            f"--dashboard-agent-listen-port={_free_port()}",
            f"--dashboard-agent-grpc-port={_free_port()}",
            f"--runtime-env-agent-port={_free_port()}",
            f"--metrics-export-port={_free_port()}",
            "--disable-usage-stats",
            "--block",
        ]

    def _spawn(self, cmd: list[str], env: dict[str, str], name: str) -> _Node:
        log = self.base / f"{name}.log"
        with log.open("wb") as out:
            proc = subprocess.Popen(
                cmd, cwd=self.base, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
            )
        node = _Node(proc, log)
        self.nodes.append(node)
        return node

    def start_head(self) -> _Node:
        cmd = [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", f"--port={self.port}"]
        cmd += ["--num-cpus=0", "--include-dashboard=false"]
        cmd += [f"--temp-dir={self.ray_tmp}", *self._ports()]
        return self._spawn(cmd, {**os.environ, **HEAD_ENV}, "head")

    def _kernel_cache(self) -> Path:
        """The worker nodes' numba cache: this process's entries for the package's folders, copied
        under the names numba gives the copy's folders (the SHA-1 of the source folder's path; the
        entries hold no path, and the copy keeps the sources' times), so a node loads the kernels
        the local run compiled instead of compiling them again (about 50 s on 2 busy cores). Where
        numba names its folders otherwise the node finds nothing and compiles."""
        ours = os.environ.get("NUMBA_CACHE_DIR")
        cache = self.base / "numba"
        for sub in ("core", "cosim", "sensors", "models", "studies") if ours else ():
            src = Path(ours or "") / f"{sub}_{hashlib.sha1(str(PACKAGE / sub).encode()).hexdigest()}"
            copy = str(self.package / "sightline" / sub)
            if src.is_dir():
                shutil.copytree(
                    src, cache / f"{sub}_{hashlib.sha1(copy.encode()).hexdigest()}", dirs_exist_ok=True
                )
        return cache

    def start_worker(self, name: str) -> _Node:
        """A worker node with 1 CPU in its own mount namespace, the study folders and the repo hidden."""
        marker = self.hidden / "hidden-from-the-worker-node"
        marker.touch()
        venv = Path(sys.prefix)
        keep = self.base / f"venv-{name}"
        lines = ["set -e", f"mount -t tmpfs -o size=1m hidden {shlex.quote(str(self.hidden))}"]
        if venv.is_relative_to(REPO):  # `make test`: .venv/ lies in the checkout
            keep.mkdir()
            lines.append(f"mount --bind {shlex.quote(str(venv))} {shlex.quote(str(keep))}")
        lines.append(f"mount -t tmpfs -o size=1m hidden {shlex.quote(str(REPO))}")
        if venv.is_relative_to(REPO):
            lines += [
                f"mkdir -p {shlex.quote(str(venv))}",
                f"mount --move {shlex.quote(str(keep))} {shlex.quote(str(venv))}",
            ]
        # the node refuses to start where it can still see what it must not
        lines.append(
            f"test ! -e {shlex.quote(str(marker))} && test ! -e {shlex.quote(str(REPO / 'pyproject.toml'))}"
        )
        ray_cmd = [sys.executable, "-m", "ray.scripts.scripts", "start", f"--address={self.address}"]
        ray_cmd += ["--num-cpus=1", *self._ports()]
        lines.append("exec " + shlex.join(ray_cmd))
        env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
        env.update(
            PYTHONPATH=str(self.package), TMPDIR=str(self.node_tmp), NUMBA_CACHE_DIR=str(self._kernel_cache())
        )
        return self._spawn([*self.prefix, "sh", "-c", "\n".join(lines)], env, name)

    def wait_started(self, node: _Node, timeout_s: float = 120.0) -> None:
        """Wait until ``node`` has joined (``ray start`` says so once its raylet is registered)."""
        deadline = time.time() + timeout_s
        while "Ray runtime started" not in node.text():
            if node.proc.poll() is not None or time.time() > deadline:
                pytest.fail(f"{node.log.name}: the node did not start:\n{node.tail()}")
            time.sleep(0.2)

    def stop(self) -> None:
        for node in reversed(self.nodes):
            node.stop()
        shutil.rmtree(self.ray_tmp, ignore_errors=True)


def test_files_come_back_whole_markers_last_and_never_outside(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    src = tmp_path / "src"
    (src / "a" / ".x.123.tmp").mkdir(parents=True)  # a writer's temporary folder: never sent
    (src / "a" / ".x.123.tmp" / "x").write_bytes(b"half")
    for rel in ("cell.json", "a/meta.json", "a/runs.parquet", "b.csv"):
        (src / rel).write_bytes(rel.encode())
    (src / "link").symlink_to(src / "b.csv")
    files = read_folder(src, src)
    assert [rel for rel, _ in files] == ["a/meta.json", "a/runs.parquet", "b.csv", "cell.json"]
    written: list[str] = []
    real = bundles.atomic_write_bytes
    monkeypatch.setattr(
        bundles, "atomic_write_bytes", lambda p, d: (written.append(Path(p).name), real(p, d))
    )
    write_files(tmp_path / "dst", files, last=COMMIT_LAST)
    assert written == ["runs.parquet", "b.csv", "meta.json", "cell.json"]
    assert read_folder(tmp_path / "dst", tmp_path / "dst") == files
    victim = tmp_path / "victim.txt"
    victim.write_text("mine")
    with pytest.raises(OutputError, match="leads outside"):
        write_files(tmp_path / "dst", (("b.csv", b"new"), ("../victim.txt", b"overwritten")))
    assert victim.read_text() == "mine" and (tmp_path / "dst" / "b.csv").read_bytes() == b"b.csv"


def _count_and_write(data_dir: str, out_dir: str) -> int:
    """A staged call's stand-in: reads a folder it was sent, writes a file beside it."""
    n = len(list(Path(data_dir).iterdir()))
    (Path(out_dir) / "n.txt").write_text(str(n))
    return n


def test_a_staged_call_sends_back_only_what_it_wrote_and_leaves_no_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    data = (("train/x/runs.parquet", b"r"), ("train/x/frames.parquet", b"f"))
    args = (Staged(0, "train/x"), Staged(1))
    value, files = run_staged(_count_and_write, args, (0, 1), data, ())
    assert value == 2 and files == ()  # written in mount 1 (not the study folder): not sent back
    value, files = run_staged(_count_and_write, (Staged(0, "train/x"), Staged(0, "train/x")), (0,), data)
    assert value == 2 and files == (("train/x/n.txt", b"2"),)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.sumo
def test_a_network_sent_as_bytes_loads_like_its_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    src = resolve_network("cross4")
    bundle = network_bundle(src)
    copy = materialize_network(bundle)
    assert copy is materialize_network(bundle)  # written once per process
    assert copy.folder.is_relative_to(tmp_path) and copy.name == src.name
    key = (copy.folder / ".build" / "build.key").stat().st_mtime_ns
    original, loaded = load_network(src), load_network(copy)
    assert (copy.folder / ".build" / "build.key").stat().st_mtime_ns == key  # the build was reused
    assert loaded.lanes.keys() == original.lanes.keys()
    assert loaded.net_file.read_bytes() == original.net_file.read_bytes()


@pytest.fixture()
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[_Cluster]:
    """A cluster whose head is starting; its worker nodes are the test's to start."""
    pytest.importorskip("ray", reason="the cluster test needs the 'ray' extra (pip install -e '.[ray]')")
    hidden = tmp_path_factory.mktemp("studies")
    base = tmp_path_factory.mktemp("nodes")
    prefix = _namespace_prefix(base)
    if prefix is None:
        pytest.skip("needs a mount namespace (unshare --mount) to hide the study folder from the worker node")
    c = _Cluster(base, hidden, prefix)
    try:
        c.start_head()
        yield c
    finally:
        c.stop()


def _study(c: _Cluster, out: Path, *flags: str) -> list[str]:
    """``sightline study run`` of the test's study into ``out`` on the cluster."""
    cmd = [sys.executable, "-m", "sightline.studies.cli", "study", "run", str(c.hidden / "cluster.yaml")]
    return [*cmd, "--out", str(out), "--executor", "ray", "--address", c.address, "--no-progress", *flags]


def _tail(path: Path) -> str:
    return path.read_text(errors="replace")[-3000:] if path.exists() else ""


@pytest.mark.sumo
@pytest.mark.slow
def test_a_study_on_a_cluster_equals_the_local_pool_and_survives_a_node_death(cluster: _Cluster) -> None:
    c = cluster
    study = c.hidden / "cluster.yaml"
    study.write_text(STUDY)
    with contextlib.redirect_stdout(io.StringIO()):  # meanwhile the head starts
        assert main(["study", "run", str(study), "--out", str(c.hidden / "local"), "--no-progress"]) == 0
    expected = (c.hidden / "local" / "summary.csv").read_bytes()
    c.wait_started(c.nodes[0])
    node1 = c.start_worker("node1")
    c.wait_started(node1)

    run = subprocess.run(_study(c, c.hidden / "ray"), capture_output=True, text=True, cwd=c.base)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert (c.hidden / "ray" / "summary.csv").read_bytes() == expected
    assert list(c.node_tmp.glob("sightline-stage-*")) == []  # every staged folder removed

    # the worker node's raylet dies while the node runs a task, once a chunk is stored; a fresh node joins
    out, log = c.hidden / "killed", c.base / "killed.log"
    with log.open("wb") as sink:
        proc = subprocess.Popen(
            _study(c, out), cwd=c.base, stdout=sink, stderr=subprocess.STDOUT, start_new_session=True
        )
    try:
        deadline = time.time() + 120
        while not (list(out.glob("cells/*/chunks/*.runs.parquet")) and node1.busy()):
            assert proc.poll() is None, "the study finished before the node could be killed"
            assert time.time() < deadline, _tail(log)
            time.sleep(0.05)
        raylet = node1.raylet()
        assert raylet is not None
        os.kill(raylet, signal.SIGKILL)
        c.wait_started(c.start_worker("node2"))
        rc = proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert node1.raylet() is None
    if rc != 0:  # Ray gave up on a task: the study continues from what it stored
        resumed = subprocess.run(_study(c, out, "--resume"), capture_output=True, text=True, cwd=c.base)
        assert resumed.returncode == 0, _tail(log) + resumed.stdout[-2000:] + resumed.stderr[-2000:]
    assert (out / "summary.csv").read_bytes() == expected, _tail(log)
