"""Render cache: content-addressed entries checked on read, re-rendered when corrupt, LRU-evicted."""
from __future__ import annotations

import multiprocessing
import os
import pickle
import time
from pathlib import Path

import numpy as np
import pytest

from harness.io.cache import (
    MAGIC,
    CacheCorruptionWarning,
    CachedRenders,
    CorruptEntry,
    RenderCache,
    decode,
    encode,
)

KEY_A, KEY_B, KEY_C = "a" * 32, "b" * 32, "c" * 32


def _renders(seed: int = 0, px: int = 16):
    g = np.random.default_rng(seed)
    return CachedRenders({"radiance": g.random((2, px, px, 3), dtype=np.float32),
                          "mask": g.random((px, px)) > 0.5,
                          "ids": np.arange(px, dtype=np.int32)},
                         {"seed": seed, "pose": (1.0, 2.0), "nested": {"k": [np.float64(0.5)]}})


class Counter:
    """A render function that counts its calls."""

    def __init__(self, seed=0):
        self.calls = 0
        self.seed = seed

    def __call__(self):
        self.calls += 1
        return _renders(self.seed)


def test_round_trip_is_exact_and_fresh_equals_cached(tmp_path):
    """A miss returns what a later hit returns (the stored bytes, read back): same arrays, same
    JSON-shaped truth (tuples as lists), so scores never depend on the cache's state."""
    cache = RenderCache(tmp_path, renders_type=CachedRenders)
    fresh = cache.get_or_render(KEY_A, Counter())
    cached = cache.get_or_render(KEY_A, Counter())
    original = _renders()
    for r in (fresh, cached):
        assert set(r.arrays) == set(original.arrays)
        for k, v in original.arrays.items():
            assert r.arrays[k].dtype == v.dtype and np.array_equal(r.arrays[k], v)
        assert r.truth == {"seed": 0, "pose": [1.0, 2.0], "nested": {"k": [0.5]}}
    assert (cache.stats.hits, cache.stats.misses, cache.stats.renders) == (1, 1, 1)


def test_renders_each_key_once(tmp_path):
    cache = RenderCache(tmp_path, renders_type=CachedRenders)
    fn = Counter()
    for _ in range(3):
        cache.get_or_render(KEY_A, fn)
    cache.get_or_render(KEY_B, fn)
    assert fn.calls == 2
    assert cache.stats.renders == 2 and cache.stats.hits == 2
    assert cache.get(KEY_C) is None and cache.stats.misses == 3


@pytest.mark.parametrize("damage", ["flip", "truncate", "header"])
def test_a_corrupt_entry_is_detected_rerendered_and_warned(tmp_path, damage):
    cache = RenderCache(tmp_path, renders_type=CachedRenders)
    cache.get_or_render(KEY_A, Counter())
    path = cache.path(KEY_A)
    blob = bytearray(path.read_bytes())
    if damage == "flip":
        blob[len(blob) // 2] ^= 0x01  # one bit inside the radiance
    elif damage == "truncate":
        blob = blob[: len(blob) // 3]
    else:
        blob[:4] = b"JUNK"
    path.write_bytes(bytes(blob))
    fn = Counter()
    with pytest.warns(CacheCorruptionWarning, match="corrupt"):
        r = cache.get_or_render(KEY_A, fn)
    assert fn.calls == 1 and cache.stats.corrupt == 1 and cache.stats.renders == 2
    assert np.array_equal(r.arrays["radiance"], _renders().arrays["radiance"])
    decode(path.read_bytes())  # the entry was rewritten whole


def test_decode_rejects_a_body_whose_hash_does_not_match():
    blob = bytearray(encode({"x": np.ones(4)}, {"a": 1}))
    assert blob.startswith(MAGIC)
    blob[-1] ^= 0xFF
    with pytest.raises(CorruptEntry, match="hash mismatch"):
        decode(bytes(blob))


def _set_last_use(cache, key, t):
    os.utime(cache.path(key), (t, t))


def test_lru_eviction_under_a_size_limit(tmp_path):
    """Room for two entries: after A and B, a hit on A makes B the least recently used, so C evicts B."""
    probe = RenderCache(tmp_path / "probe", max_bytes=None, renders_type=CachedRenders)
    probe.put(KEY_A, _renders())
    size = probe.size_bytes()
    cache = RenderCache(tmp_path / "c", max_bytes=int(2.5 * size), renders_type=CachedRenders)
    cache.get_or_render(KEY_A, Counter(0))
    cache.get_or_render(KEY_B, Counter(1))
    now = time.time()
    _set_last_use(cache, KEY_A, now - 100)
    _set_last_use(cache, KEY_B, now - 50)
    assert cache.get(KEY_A) is not None  # A is now the most recently used
    cache.get_or_render(KEY_C, Counter(2))
    assert cache.contains(KEY_A) and cache.contains(KEY_C) and not cache.contains(KEY_B)
    assert cache.stats.evictions == 1
    assert cache.size_bytes() <= cache.max_bytes
    fn = Counter(1)
    cache.get_or_render(KEY_B, fn)  # evicted: rendered again
    assert fn.calls == 1


def test_an_entry_larger_than_the_limit_is_kept_alone(tmp_path):
    cache = RenderCache(tmp_path, max_bytes=10, renders_type=CachedRenders)
    cache.get_or_render(KEY_A, Counter())
    cache.get_or_render(KEY_B, Counter())
    assert not cache.contains(KEY_A) and cache.contains(KEY_B)


def test_pickles_as_its_settings_with_fresh_counters(tmp_path):
    cache = RenderCache(tmp_path, max_bytes=1234, renders_type=CachedRenders)
    cache.get_or_render(KEY_A, Counter())
    copy = pickle.loads(pickle.dumps(cache))
    assert (copy.root, copy.max_bytes) == (cache.root, 1234)
    assert copy.stats.renders == 0
    assert copy.get(KEY_A) is not None


def test_rejects_keys_that_are_not_content_addresses(tmp_path):
    with pytest.raises(ValueError, match="not a render key"):
        RenderCache(tmp_path).path("../../etc/passwd")


#: How long the lock test waits for each step (a process start, the lock queue) before failing.
LOCK_TEST_DEADLINE_S = 60.0


def _wait_for(condition, what: str, deadline_s: float = LOCK_TEST_DEADLINE_S) -> None:
    """Poll ``condition()`` until it holds; fail naming ``what`` when the deadline passes."""
    end = time.monotonic() + deadline_s
    while not condition():
        if time.monotonic() > end:
            pytest.fail(f"timed out after {deadline_s} s waiting for {what}")
        time.sleep(0.01)


def _render_until_released(root: str, marker_dir: str) -> None:
    def render():
        # Leave a mark per render, then hold the key's lock until the test releases it.
        Path(marker_dir, f"render-{os.getpid()}").write_text("x")
        release = Path(marker_dir, "release")
        end = time.monotonic() + LOCK_TEST_DEADLINE_S
        while not release.exists():
            if time.monotonic() > end:
                raise TimeoutError("the test never released the render")
            time.sleep(0.01)
        return _renders()
    RenderCache(root, renders_type=CachedRenders).get_or_render(KEY_A, render)


def _blocked_on_flock(pid: int, path: Path) -> bool:
    """Whether process ``pid`` waits for an flock on ``path`` (a ``->`` line of /proc/locks)."""
    try:
        inode = f":{path.stat().st_ino} "
    except FileNotFoundError:  # no process has taken the lock yet
        return False
    for line in Path("/proc/locks").read_text().splitlines():
        fields = line.split()
        if "->" in fields and "FLOCK" in fields and str(pid) in fields and inode in line:
            return True
    return False


@pytest.mark.skipif(not Path("/proc/locks").exists(), reason="needs Linux's /proc/locks to see a waiting flock")
def test_two_processes_render_a_key_once(tmp_path):
    """The per-key lock: the second process waits for the first one's entry instead of rendering.

    The first process renders and holds the lock until the test has seen, in /proc/locks, the
    second one blocked on that lock, so the test fails if the second one does not queue."""
    marks = tmp_path / "marks"
    marks.mkdir()
    root = tmp_path / "c"
    ctx = multiprocessing.get_context("spawn")
    first, second = (ctx.Process(target=_render_until_released, args=(str(root), str(marks))) for _ in range(2))
    first.start()
    try:
        _wait_for(lambda: (marks / f"render-{first.pid}").exists(), "the first process to start rendering")
        second.start()
        lock_file = root / ".locks" / f"{KEY_A}.lock"
        _wait_for(lambda: _blocked_on_flock(second.pid, lock_file), "the second process to queue on the lock")
        (marks / "release").write_text("go")
        for p in (first, second):
            p.join(LOCK_TEST_DEADLINE_S)
            assert p.exitcode == 0
    finally:
        for p in (first, second):
            if p.is_alive():
                p.kill()
    assert sorted(m.name for m in marks.iterdir()) == ["release", f"render-{first.pid}"]


@pytest.mark.parametrize("how", ["copy", "symlink"])
def test_an_entry_under_another_key_is_corrupt_and_rerendered(tmp_path, how):
    """Before: a valid entry copied or linked under another key was used silently (another
    experiment's renders, cache_corrupt = 0). The key is inside the hashed content now."""
    cache = RenderCache(tmp_path, renders_type=CachedRenders)
    cache.get_or_render(KEY_A, Counter(seed=1))
    if how == "copy":
        cache.path(KEY_B).write_bytes(cache.path(KEY_A).read_bytes())
    else:
        cache.path(KEY_B).symlink_to(cache.path(KEY_A))
    fn = Counter(seed=2)
    with pytest.warns(CacheCorruptionWarning, match="stored under another key"):
        r = cache.get_or_render(KEY_B, fn)
    assert fn.calls == 1 and cache.stats.corrupt == 1
    assert np.array_equal(r.arrays["radiance"], _renders(2).arrays["radiance"])
    assert not cache.path(KEY_B).is_symlink()
    assert cache.get(KEY_A).truth["seed"] == 1  # the original is untouched


def test_a_directory_in_place_of_an_entry_is_treated_as_corrupt(tmp_path):
    cache = RenderCache(tmp_path, renders_type=CachedRenders)
    cache.path(KEY_A).mkdir(parents=True)
    (cache.path(KEY_A) / "junk").write_text("x")
    fn = Counter()
    with pytest.warns(CacheCorruptionWarning, match="is a directory"):
        cache.get_or_render(KEY_A, fn)
    assert fn.calls == 1 and cache.stats.corrupt == 1 and cache.path(KEY_A).is_file()


def test_temporaries_of_killed_writers_are_removed_when_old(tmp_path):
    """A writer killed between its temporary and the rename leaves ``.<key>.renders.*.tmp``;
    opening the cache removes those older than ``STALE_TEMPORARY_S`` and leaves fresh ones (a
    writer still at work)."""
    from harness.io.cache import STALE_TEMPORARY_S
    tmp_path.joinpath("sub").mkdir()
    old, fresh = tmp_path / f".{KEY_A}.renders.x1.tmp", tmp_path / f".{KEY_B}.renders.x2.tmp"
    for p in (old, fresh):
        p.write_bytes(b"half an entry")
    t = time.time() - STALE_TEMPORARY_S - 60
    os.utime(old, (t, t))
    RenderCache(tmp_path)
    assert not old.exists() and fresh.exists()


@pytest.mark.parametrize("umask, file_mode, dir_mode", [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700)])
def test_entries_and_outputs_honour_the_umask(tmp_path, umask, file_mode, dir_mode):
    """Before: entries and outputs were 0600/0700 whatever the umask (mkstemp/mkdtemp), so a
    team could not share a cache or serve a report."""
    from harness.io.atomic import atomic_directory, write_json
    old = os.umask(umask)
    try:
        cache = RenderCache(tmp_path / "cache", renders_type=CachedRenders)
        cache.get_or_render(KEY_A, Counter())
        write_json(tmp_path / "out" / "plan.json", {"a": 1})
        with atomic_directory(tmp_path / "dataset") as d:
            (d / "x").write_text("x")
    finally:
        os.umask(old)
    assert cache.path(KEY_A).stat().st_mode & 0o777 == file_mode
    assert (tmp_path / "out" / "plan.json").stat().st_mode & 0o777 == file_mode
    assert (tmp_path / "dataset").stat().st_mode & 0o777 == dir_mode
