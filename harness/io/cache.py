"""The render cache: each experiment's renders (arrays + JSON truth) stored once under their content
address, so that a sweep re-senses and re-scores them as often as it likes.

Keys come from :func:`harness.experiment.spec.render_key` (the render-relevant part of the
specification, the renderer and scene-code versions). One entry is one file, ``<key>.renders``::

    b"CRANEVAL-RENDERS 2\\n" + <64 hex: sha256 of the body> + b"\\n" + <body: an .npz archive>

The body holds every array plus the truth as UTF-8 JSON (``__truth__``) and the entry's own key
(``__key__``), so the hash binds the entry to its key: an entry copied or linked under another key
is corrupt, not another experiment's renders used silently. Entries of format 1 (without the key)
are re-rendered as misses. A single file is written
with one rename (a killed writer leaves no half entry) and evicted with one unlink (a reader never
sees half an entry). Every read checks the hash and the key; an entry that does not match (or a
directory in its place) is deleted, re-rendered and reported with a :class:`CacheCorruptionWarning`.
Temporaries of writers killed before their rename are removed when a cache is opened, once older
than :data:`STALE_TEMPORARY_S`. Entries get the umask's file mode (shareable with ``umask 002``).

Least-recently-used eviction keeps the total under ``max_bytes``: a hit touches its file's mtime,
and after each write the oldest entries go until the rest fit (the entry just written stays even
when it alone is larger). A per-key lock file (``flock``) makes concurrent workers, in processes
on one machine or on machines that share the directory, render each key once: the second waits and
then reads the first one's entry.

Renders come back as the same type whether rendered or read: on a miss the freshly written bytes
are decoded again, so truth that JSON changes (tuples -> lists, numpy scalars -> numbers) is
changed the same way for a fresh render as for a cached one, and a sweep's scores never depend on
the state of the cache.
"""
from __future__ import annotations

import dataclasses
import fcntl
import hashlib
import io
import json
import os
import re
import shutil
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from harness.errors import UsageError
from harness.io.atomic import _json_default, atomic_path

MAGIC = b"CRANEVAL-RENDERS 2\n"
#: The header of entries written before the key was stored in them (read as misses).
_OLD_MAGIC = b"CRANEVAL-RENDERS 1\n"
SUFFIX = ".renders"
_TRUTH = "__truth__"
_KEY = "__key__"
#: A writer's temporary older than this [s] belongs to a killed writer and is removed on open.
STALE_TEMPORARY_S = 3600.0
_KEY_RE = re.compile(r"^[0-9a-zA-Z_-]{8,128}$")
#: Default size limit: a few hundred small renders or a few dozen full sequences.
DEFAULT_MAX_BYTES = 20 * 2**30


class CacheCorruptionWarning(RuntimeWarning):
    """A cache entry failed its hash check on read (it is re-rendered)."""


@dataclass
class CachedRenders:
    """Renders as read from the cache when :mod:`harness.experiment.pipeline`'s type is not available."""

    arrays: dict[str, np.ndarray]
    truth: dict


@dataclass
class CacheStats:
    """What a cache object has done: tests assert "no new renders" on these."""

    hits: int = 0
    misses: int = 0
    renders: int = 0
    corrupt: int = 0
    evictions: int = 0
    bytes_written: int = 0

    def __sub__(self, other: "CacheStats") -> "CacheStats":
        return CacheStats(**{f.name: getattr(self, f.name) - getattr(other, f.name)
                             for f in dataclasses.fields(self)})

    def __add__(self, other: "CacheStats") -> "CacheStats":
        return CacheStats(**{f.name: getattr(self, f.name) + getattr(other, f.name)
                             for f in dataclasses.fields(self)})

    def copy(self) -> "CacheStats":
        return dataclasses.replace(self)


def _default_renders_type():
    try:
        from harness.render.renders import Renders
    except ModuleNotFoundError as exc:
        if exc.name != "harness.experiment.pipeline":
            raise
        return CachedRenders
    return Renders


def encode(arrays: dict[str, np.ndarray], truth: dict, *, key: str = "") -> bytes:
    """One cache entry's bytes: header with the body's hash, then the npz body (with ``key``)."""
    for reserved in (_TRUTH, _KEY):
        if reserved in arrays:
            raise ValueError(f"array name {reserved!r} is reserved by the render cache")
    buf = io.BytesIO()
    truth_bytes = json.dumps(truth, default=_json_default, allow_nan=True).encode()
    # Uncompressed: radiance is float noise that deflate barely shrinks, and reads stay fast.
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()},
             **{_TRUTH: np.frombuffer(truth_bytes, dtype=np.uint8),
                _KEY: np.frombuffer(key.encode("ascii"), dtype=np.uint8)})
    body = buf.getvalue()
    return MAGIC + hashlib.sha256(body).hexdigest().encode() + b"\n" + body


class CorruptEntry(ValueError):
    """The bytes are not a valid entry (bad header, hash mismatch, unreadable body)."""


class StaleEntry(CorruptEntry):
    """An entry of an earlier format (no key inside): not damaged, just not trusted any more."""


def decode(blob: bytes, *, key: str | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """Arrays and truth of an entry, or CorruptEntry if its hash or structure is wrong or (with
    ``key``) it was stored under another key."""
    if blob.startswith(_OLD_MAGIC):
        raise StaleEntry("format 1, without its key")
    head = len(MAGIC) + 65
    if len(blob) < head or not blob.startswith(MAGIC) or blob[head - 1:head] != b"\n":
        raise CorruptEntry("bad header")
    expected = blob[len(MAGIC):head - 1].decode("ascii", "replace")
    body = memoryview(blob)[head:]
    if hashlib.sha256(body).hexdigest() != expected:
        raise CorruptEntry("hash mismatch")
    try:
        with np.load(io.BytesIO(body), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files if k not in (_TRUTH, _KEY)}
            truth = json.loads(z[_TRUTH].tobytes().decode()) if _TRUTH in z.files else None
            stored = z[_KEY].tobytes().decode("ascii", "replace") if _KEY in z.files else None
    except Exception as exc:  # a body that hashes right but does not parse: written by a bug
        raise CorruptEntry(f"unreadable body ({type(exc).__name__}: {exc})") from None
    if not isinstance(truth, dict):
        raise CorruptEntry("no truth record")
    if key is not None and stored != key:
        raise CorruptEntry(f"stored under another key ({stored!r}), copied or linked here")
    return arrays, truth


class RenderCache:
    """Content-addressed store of renders with a size limit and LRU eviction.

    ======================  =====================================================================
    argument                meaning
    ======================  =====================================================================
    ``root``                directory of the entries (created on first write)
    ``max_bytes``           size limit [bytes] over all entries; None: no limit
    ``renders_type``        what :meth:`get_or_render` returns: called as ``(arrays=, truth=)``;
                            default :class:`harness.experiment.pipeline.Renders` (``CachedRenders`` without it)
    ======================  =====================================================================

    A cache object pickles as its settings (not its counters), so each worker process counts what
    it does itself; :func:`harness.sweep.executor.run_task` reports the difference per task.
    """

    def __init__(self, root: str | Path, *, max_bytes: int | None = DEFAULT_MAX_BYTES, renders_type=None):
        if max_bytes is not None and max_bytes <= 0:
            raise UsageError(f"render cache size limit must be positive, got {max_bytes} bytes")
        self.root = Path(root)
        self.max_bytes = max_bytes
        self._renders_type = renders_type
        self.stats = CacheStats()
        self.remove_stale_temporaries()

    def remove_stale_temporaries(self, *, older_than_s: float = STALE_TEMPORARY_S) -> int:
        """Remove writers' temporaries (``.<key>.renders.*.tmp``) older than ``older_than_s``: their
        writer was killed before its rename (a live one renames within seconds). Returns how many."""
        if not self.root.is_dir():
            return 0
        removed, cutoff = 0, time.time() - older_than_s
        for p in self.root.glob(f".*{SUFFIX}.*.tmp"):
            try:
                if p.lstat().st_mtime < cutoff:
                    p.unlink()
                    removed += 1
            except FileNotFoundError:  # another process removed it first
                continue
        return removed

    def __getstate__(self):
        return {"root": str(self.root), "max_bytes": self.max_bytes, "renders_type": self._renders_type}

    def __setstate__(self, state):
        self.__init__(state["root"], max_bytes=state["max_bytes"], renders_type=state["renders_type"])

    def __repr__(self) -> str:
        return f"RenderCache({str(self.root)!r}, max_bytes={self.max_bytes})"

    @property
    def renders_type(self):
        if self._renders_type is None:
            self._renders_type = _default_renders_type()
        return self._renders_type

    # -- paths and locks ------------------------------------------------------------------------
    def path(self, key: str) -> Path:
        if not _KEY_RE.match(key):
            raise ValueError(f"not a render key: {key!r}")
        return self.root / f"{key}{SUFFIX}"

    @contextmanager
    def _lock(self, name: str):
        locks = self.root / ".locks"
        locks.mkdir(parents=True, exist_ok=True)
        with open(locks / f"{name}.lock", "a+b") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    # -- reading and writing --------------------------------------------------------------------
    def _read(self, key: str):
        """Decoded entry, or None when absent; a corrupt entry is removed (warned, counted)."""
        path = self.path(key)
        try:
            blob = path.read_bytes()
        except FileNotFoundError:
            return None
        except IsADirectoryError:
            self._corrupt(path, "is a directory")
            shutil.rmtree(path, ignore_errors=True)
            return None
        try:
            arrays, truth = decode(blob, key=key)
        except StaleEntry:
            path.unlink(missing_ok=True)  # an older craneval's entry: a plain miss
            return None
        except CorruptEntry as exc:
            self._corrupt(path, str(exc))
            path.unlink(missing_ok=True)  # a link goes, not what it points to
            return None
        try:  # LRU order is mtime order; an entry evicted meanwhile is still ours to use
            os.utime(path)
        except FileNotFoundError:
            pass
        return self.renders_type(arrays=arrays, truth=truth)

    def _corrupt(self, path: Path, why: str) -> None:
        self.stats.corrupt += 1
        warnings.warn(f"render cache entry {path} is corrupt ({why}); re-rendering it",
                      CacheCorruptionWarning, stacklevel=4)

    def contains(self, key: str) -> bool:
        """Whether an entry exists (not checked: :meth:`get` checks)."""
        return self.path(key).exists()

    def get(self, key: str):
        """The renders under ``key`` (checked), or None; counts a hit or a miss."""
        out = self._read(key)
        if out is None:
            self.stats.misses += 1
        else:
            self.stats.hits += 1
        return out

    def put(self, key: str, renders) -> object:
        """Store renders (anything with ``arrays`` and ``truth``); returns them as read back."""
        blob = encode(dict(renders.arrays), dict(renders.truth), key=key)
        with atomic_path(self.path(key), suffix=".tmp") as tmp:
            tmp.write_bytes(blob)
        self.stats.bytes_written += len(blob)
        self.evict(keep=key)
        arrays, truth = decode(blob, key=key)
        return self.renders_type(arrays=arrays, truth=truth)

    def get_or_render(self, key: str, render: Callable[[], object]):
        """The renders under ``key``: read and checked, or made by ``render()`` and stored.

        Only one process renders a key at a time; others wait for its entry.
        """
        out = self._read(key)  # the common case needs no lock
        if out is not None:
            self.stats.hits += 1
            return out
        with self._lock(key):
            out = self._read(key)  # another worker may have written it while we waited
            if out is not None:
                self.stats.hits += 1
                return out
            self.stats.misses += 1
            fresh = render()
            self.stats.renders += 1
            return self.put(key, fresh)

    # -- size limit -----------------------------------------------------------------------------
    def entries(self) -> list[tuple[Path, int, float]]:
        """(path, size [bytes], last use [s since the epoch]) of every entry, oldest first."""
        out = []
        if not self.root.is_dir():
            return out
        for p in self.root.glob(f"*{SUFFIX}"):
            try:
                st = p.stat()
            except FileNotFoundError:
                continue
            out.append((p, st.st_size, st.st_mtime))
        out.sort(key=lambda e: (e[2], e[0].name))
        return out

    def size_bytes(self) -> int:
        return sum(size for _, size, _ in self.entries())

    def evict(self, *, keep: str | None = None) -> int:
        """Remove least-recently-used entries until the total fits ``max_bytes``; returns how many."""
        if self.max_bytes is None:
            return 0
        keep_path = self.path(keep) if keep else None
        removed = 0
        with self._lock("evict"):
            entries = self.entries()
            total = sum(size for _, size, _ in entries)
            for path, size, _ in entries:
                if total <= self.max_bytes:
                    break
                if path == keep_path:
                    continue
                path.unlink(missing_ok=True)
                total -= size
                removed += 1
        self.stats.evictions += removed
        return removed

    def clear(self) -> None:
        for path, _, _ in self.entries():
            path.unlink(missing_ok=True)


def default_cache_dir() -> Path:
    """``$CRANEVAL_CACHE``, else ``$XDG_CACHE_HOME/craneval/renders`` (``~/.cache/...``)."""
    env = os.environ.get("CRANEVAL_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "craneval" / "renders"


__all__ = ["RenderCache", "CacheStats", "CachedRenders", "CacheCorruptionWarning", "CorruptEntry", "StaleEntry",
           "STALE_TEMPORARY_S",
           "encode", "decode", "default_cache_dir", "DEFAULT_MAX_BYTES"]
