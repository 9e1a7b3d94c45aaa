"""Where and with what a result was made: git commit, user and host, software versions, and digests
of the code that decides what a render contains.

One home for what the results store, the gate and the paper job each stamped on their outputs.
Failure values are uniform: an unknown commit is ``""`` with ``dirty = None``, an unknown user
``"?"``.

**Code digests.** The render cache and the gate's comparability are keyed by
:func:`render_code_digest` instead of a hand-bumped version: the sha256 of the source of every
project module that the renderer's entry points import (transitively, lazy imports included, found
by reading the source), so that an edit to a scene builder, the renderer, an integrator or the
truth pass that forgets a bump can no longer reuse stale renders or call two renderers comparable.
The digest over-approximates (a docstring edit changes it too): a spurious cache miss costs a
render, a missed change costs wrong results.
"""
from __future__ import annotations

import ast
import functools
import getpass
import hashlib
import importlib.metadata as md
import os
import platform
import socket
import subprocess
from datetime import datetime, timezone
from pathlib import Path

#: The project's source root (holding ``harness``, ``scenes``, ``sensors``).
SOURCE_ROOT = Path(__file__).resolve().parents[1]
#: Project packages whose modules can be part of a digest.
PROJECT_PACKAGES = ("harness", "scenes", "sensors")
#: What decides a render's radiance and truth: the renderer's entry points. Their import closure
#: within the project is digested (the camera model and the modules under test are not in it:
#: renders are radiance and exact truth; sensing happens after the cache).
RENDER_ENTRY_POINTS = ("harness.render.renders",)


def git_commit(path: str | Path | None = None) -> tuple[str, bool | None]:
    """``(commit, dirty)`` of the checkout that holds craneval; ``("", None)`` when not in git."""
    where = Path(path) if path else SOURCE_ROOT
    try:
        head = subprocess.run(["git", "-C", str(where), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return "", None
        status = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=30)
        return head.stdout.strip(), bool(status.stdout.strip()) if status.returncode == 0 else None
    except (OSError, subprocess.TimeoutExpired):
        return "", None


def commit_text() -> str:
    """The commit as one line: ``sha`` or ``sha (uncommitted changes)``; ``""`` outside git."""
    sha, dirty = git_commit()
    return f"{sha}{' (uncommitted changes)' if dirty else ''}"


def host_name() -> str:
    return socket.gethostname()


def user_name() -> str:
    """The login name; ``"?"`` where there is no user database (some containers)."""
    try:
        return getpass.getuser()
    except Exception:
        return "?"


def user_at_host() -> str:
    """``user@host``: the gate compares wall-clock metrics only between runs of one host."""
    return f"{user_name()}@{host_name()}"


def worker_name() -> str:
    return f"{host_name()}:{os.getpid()}"


def now_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _dist_version(*names: str) -> str:
    for n in names:
        try:
            return md.version(n)
        except md.PackageNotFoundError:
            continue
    return ""


@functools.lru_cache(maxsize=1)
def software_versions() -> dict[str, str]:
    """Versions of what a task runs with, from package metadata (no heavy imports)."""
    return {"craneval": _dist_version("craneval"), "mitsuba": _dist_version("mitsuba"),
            "drjit": _dist_version("drjit"),
            "opencv": _dist_version("opencv-python-headless", "opencv-python", "opencv-contrib-python",
                                    "opencv-contrib-python-headless"),
            "numpy": _dist_version("numpy"), "python": platform.python_version()}


# ---------------------------------------------------------------------------------------------
# Code digests


def _module_file(name: str, root: Path) -> Path | None:
    p = root.joinpath(*name.split("."))
    if (p / "__init__.py").is_file():
        return p / "__init__.py"
    return p.with_suffix(".py") if p.with_suffix(".py").is_file() else None


def _project_imports(path: Path, root: Path) -> set[str]:
    """The project modules a file imports anywhere (module-level or inside functions), and the
    packages above each (their ``__init__`` runs on import)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for n in names:
            if n.split(".")[0] not in PROJECT_PACKAGES:
                continue
            parts = n.split(".")
            for k in range(1, len(parts) + 1):
                if _module_file(".".join(parts[:k]), root) is not None:
                    out.add(".".join(parts[:k]))
    return out


def import_closure(entry_points, root: Path = SOURCE_ROOT) -> dict[str, Path]:
    """Every project module reachable from ``entry_points`` through imports: name -> file."""
    todo, seen = list(entry_points), {}
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        f = _module_file(name, root)
        if f is None:
            raise ValueError(f"{name!r} is not a module under {root}")
        seen[name] = f
        todo += sorted(_project_imports(f, root) - set(seen))
    return seen


def source_digest(files: dict[str, Path]) -> str:
    """sha256 (32 hex digits) over the modules' names and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(files):
        data = files[name].read_bytes()
        h.update(f"{name}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()[:32]


@functools.lru_cache(maxsize=1)
def render_code_digest() -> str:
    """Digest of the code that decides what a render contains (see the module docstring)."""
    return source_digest(import_closure(RENDER_ENTRY_POINTS))
