"""The one module that imports Mitsuba and Dr.Jit: chooses the variant, the libLLVM and the threads.

Order of preference: ``cuda_ad_rgb`` where a CUDA GPU works, ``llvm_ad_rgb`` with the newest
libLLVM >= 17, ``scalar_rgb`` with a warning. Each candidate is probed in a subprocess, because a
bad libLLVM (15) aborts the whole process instead of raising, and ``cuda_ad_rgb`` can be selected
on a machine without a GPU and fail only at first use. Probe results are cached on disk per
interpreter, library path and versions, so the probe costs its seconds once per machine.
"""
from __future__ import annotations

import glob
import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

from harness.errors import RenderError

MIN_LLVM_MAJOR = 17
VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")
_LLVM_GLOBS = ("/usr/lib/*-linux-gnu/libLLVM*.so*", "/usr/lib/llvm-*/lib/libLLVM*.so*",
               "/usr/lib64/libLLVM*.so*", "/usr/local/lib/libLLVM*.so*")
_PROBE_TIMEOUT_S = 180

# A render that exercises dr.minimum (what libLLVM 15 cannot compile) and the CUDA driver.
_PROBE_SCRIPT = r"""
import sys, mitsuba as mi, drjit as dr
v = sys.argv[1]
if v.startswith('cuda') and not dr.has_backend(dr.JitBackend.CUDA):
    print('no CUDA device'); sys.exit(3)
mi.set_variant(v)
s = mi.load_dict({'type': 'scene', 'integrator': {'type': 'path'},
    'sensor': {'type': 'perspective', 'film': {'type': 'hdrfilm', 'width': 8, 'height': 8}},
    'e': {'type': 'constant'}, 'b': {'type': 'sphere', 'center': [0, 0, 3]}}, optimize=False)
img = mi.render(s, spp=2)
x = dr.minimum(img.array, 0.5)
dr.eval(x); dr.sync_thread()
print('ok', mi.__version__, dr.__version__)
"""


@dataclass(frozen=True)
class BackendInfo:
    """What ``craneval doctor`` prints: the chosen variant and why."""

    variant: str
    libllvm_path: str | None
    libllvm_major: int | None
    mitsuba_version: str
    drjit_version: str
    thread_count: int
    probes: dict[str, str]

    @property
    def fast(self) -> bool:
        return self.variant != "scalar_rgb"


def _llvm_major(path: str) -> int | None:
    m = re.search(r"libLLVM-?(\d+)", os.path.basename(path))
    return int(m.group(1)) if m else None


def find_libllvm() -> str | None:
    """The newest libLLVM >= 17 on this machine (``DRJIT_LIBLLVM_PATH`` wins when set and usable)."""
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env and os.path.exists(env):
        return env
    best: tuple[int, str] | None = None
    for pattern in _LLVM_GLOBS:
        for path in glob.glob(pattern):
            major = _llvm_major(path)
            if major is None or major < MIN_LLVM_MAJOR:
                continue
            if best is None or major > best[0]:
                best = (major, path)
    return best[1] if best else None


def _cache_file() -> Path:
    root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "craneval"
    return root / "backend-probe.json"


def _probe(variant: str, llvm: str | None) -> tuple[bool, str]:
    """Run the probe script in a fresh interpreter; (ok, one-line message)."""
    import importlib.metadata as md
    key_src = json.dumps([sys.executable, variant, llvm, md.version("mitsuba"), md.version("drjit")])
    key = hashlib.sha256(key_src.encode()).hexdigest()[:16]
    cache = _cache_file()
    try:
        entries = json.loads(cache.read_text())
    except (OSError, ValueError):
        entries = {}
    if key in entries:
        ok, msg = entries[key]
        return bool(ok), str(msg)
    env = dict(os.environ)
    if llvm:
        env["DRJIT_LIBLLVM_PATH"] = llvm
    try:
        p = subprocess.run([sys.executable, "-c", _PROBE_SCRIPT, variant], env=env,
                           capture_output=True, text=True, timeout=_PROBE_TIMEOUT_S)
        ok = p.returncode == 0
        tail = (p.stdout + p.stderr).strip().splitlines()
        msg = tail[-1] if tail else f"exit {p.returncode}"
        if not ok and p.returncode < 0:
            msg = f"killed by signal {-p.returncode}: {msg}"
    except subprocess.TimeoutExpired:
        ok, msg = False, f"probe timed out after {_PROBE_TIMEOUT_S} s"
    entries[key] = [ok, msg]
    try:  # the cache is a convenience: a read-only home must not stop a render
        cache.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=cache.parent, prefix=".probe-")
        with os.fdopen(fd, "w") as f:
            json.dump(entries, f)
        os.replace(tmp, cache)
    except OSError:
        pass
    return ok, msg


_STATE: dict = {}


def choose_variant(preferred: str | None = None) -> tuple[str, str | None, dict[str, str]]:
    """Pick the fastest variant that renders here; ``preferred`` (or ``CRANEVAL_VARIANT``) forces one."""
    preferred = preferred or os.environ.get("CRANEVAL_VARIANT") or None
    if preferred is not None and preferred not in VARIANTS:
        raise RenderError(f"unknown Mitsuba variant {preferred!r}; choose one of {', '.join(VARIANTS)}")
    llvm = find_libllvm()
    probes: dict[str, str] = {}
    candidates = [preferred] if preferred else list(VARIANTS)
    for v in candidates:
        if v == "llvm_ad_rgb" and llvm is None:
            probes[v] = f"skipped: no libLLVM >= {MIN_LLVM_MAJOR} found (install Debian's libllvm19)"
            continue
        ok, msg = _probe(v, llvm if v != "scalar_rgb" else None)
        probes[v] = ("ok: " if ok else "failed: ") + msg
        if ok:
            return v, llvm, probes
    raise RenderError("no Mitsuba variant can render here: " + "; ".join(f"{k} {m}" for k, m in probes.items()))


def mitsuba(*, variant: str | None = None, threads: int | None = None):
    """Mitsuba with the variant set (imported once per process); returns the ``mitsuba`` module.

    ``threads`` (or ``CRANEVAL_THREADS``) sets Dr.Jit's worker threads; default: all cores.
    """
    if "mi" not in _STATE:
        v, llvm, probes = choose_variant(variant)
        if llvm:
            # Must be set before drjit is first imported: it reads the variable once.
            os.environ["DRJIT_LIBLLVM_PATH"] = llvm
        if v == "scalar_rgb":
            warnings.warn("craneval renders with the slow scalar_rgb variant; for the ~9x faster CPU "
                          "backend install a libLLVM >= 17 (Debian: apt-get install libllvm19)",
                          RuntimeWarning, stacklevel=2)
        import drjit as dr
        import mitsuba as mi
        mi.set_variant(v)
        _STATE.update(mi=mi, dr=dr, variant=v, llvm=llvm, probes=probes)
    elif variant is not None and variant != _STATE["variant"]:
        raise RenderError(f"this process already renders with {_STATE['variant']}; "
                          f"cannot switch to {variant} (start a new process)")
    env_threads = os.environ.get("CRANEVAL_THREADS")
    if threads is None and env_threads:
        try:
            threads = int(env_threads)
        except ValueError:
            raise RenderError(f"CRANEVAL_THREADS must be a positive integer, got {env_threads!r}") from None
    if threads is not None:
        if threads < 1:
            raise RenderError(f"thread count must be >= 1, got {threads}")
        _STATE["dr"].set_thread_count(threads)
    return _STATE["mi"]


def drjit():
    """Dr.Jit, after :func:`mitsuba` has set the variant."""
    mitsuba()
    return _STATE["dr"]


def info() -> BackendInfo:
    mi = mitsuba()
    dr = _STATE["dr"]
    llvm = _STATE["llvm"] if _STATE["variant"] == "llvm_ad_rgb" else None
    return BackendInfo(variant=_STATE["variant"], libllvm_path=llvm,
                       libllvm_major=_llvm_major(llvm) if llvm else None,
                       mitsuba_version=mi.__version__, drjit_version=dr.__version__,
                       thread_count=int(dr.thread_count()), probes=dict(_STATE["probes"]))


def info_dict() -> dict:
    return asdict(info())
