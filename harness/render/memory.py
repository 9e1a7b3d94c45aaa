"""Will a scenario's renders fit? Their buffers' memory against this machine's, before rendering.

A 16384 x 16384 camera lies inside the scenario's allowed range, but its renders need tens of GiB:
the renderer would just try to allocate them (and be killed), and with ``render.resolution_scale``
4 on top Dr.Jit fails after the scene load with "invalid size". :func:`render_problems` says so
before rendering, with the estimate and the limit, in milliseconds; :func:`check_renderable` is the
step the commands that render run after validating (not validation itself: a finished sweep's
results must stay readable on a smaller machine than the one that rendered them).

The estimate counts what grows with the pixel count and holds at once while one task renders
(measured on paper-lab as the growth of peak RSS, ``getrusage`` ``ru_maxrss``, over one render
after loading the scene, llvm_ad_rgb, at render scales 2 and 4 and spp 1 and 4):

* the peak of one pass over the largest camera: the radiance pass grows 44 B/px and does not
  grow with spp (Mitsuba splits the samples into passes; its wavefront is not stored per
  sample), the truth pass (``aov``, then float64 positions and object ids in NumPy) 110 B/px;
* what the stereo capture keeps of both views meanwhile: float32 RGB radiance (12 B/px), float64
  truth positions (24 B/px) and int32 object ids (4 B/px) per view, and the pair's float32
  disparities and a visibility mask (9 B/px).

Frames of a sway sequence and the modules under test come on top; the estimate is a lower bound.
Dr.Jit indexes a wavefront (pixels x samples per pass) with 32 bits, and Mitsuba cannot split
below one sample per pixel: a view of 2^32 pixels or more cannot render at all.
"""
from __future__ import annotations

import os

#: Peak growth of the truth pass over one view, the larger of the two passes [bytes per pixel].
PASS_PEAK_BYTES_PER_PX = 110
#: What the stereo capture keeps per view (RGB float32 12 + position float64 24 + id int32 4) [B/px].
STEREO_VIEW_BYTES_PER_PX = 40
#: The pair's truth (disparity and vertical disparity float32, visibility mask) [B/px].
STEREO_PAIR_BYTES_PER_PX = 9
#: Dr.Jit's largest wavefront: 32-bit indices [elements].
DRJIT_MAX_WAVEFRONT = 2**32 - 1


def available_memory_bytes() -> int | None:
    """Memory this machine can give a new allocation now [bytes]: ``MemAvailable`` of
    ``/proc/meminfo`` (Linux), else the physical memory (``os.sysconf``); None when unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return None


def _pixels(scn, which: str) -> tuple[int, int]:
    from scenes.rig import camera_spec
    cam = camera_spec(scn, which)
    return cam.width_px, cam.height_px


def render_memory_bytes(scn) -> int:
    """Lower bound of the memory one task's renders of ``scn`` hold at once [bytes] (module docstring)."""
    stereo = _pixels(scn, "stereo_camera")
    sway = _pixels(scn, "sway_camera")
    largest_px = max(stereo[0] * stereo[1], sway[0] * sway[1])
    stereo_px = stereo[0] * stereo[1]
    return (largest_px * PASS_PEAK_BYTES_PER_PX
            + stereo_px * (2 * STEREO_VIEW_BYTES_PER_PX + STEREO_PAIR_BYTES_PER_PX))


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def render_problems(scn, *, available_bytes: int | None = None, memory: bool = True) -> list[str]:
    """Why ``scn`` cannot be rendered on this machine (empty: it can), each naming the numbers.

    ``available_bytes`` defaults to :func:`available_memory_bytes` (not checked where unknown);
    ``memory=False`` checks only Dr.Jit's limit (renders on other machines, e.g. Dask workers).
    """
    problems = []
    for which in ("stereo_camera", "sway_camera"):
        w, h = _pixels(scn, which)
        if w * h > DRJIT_MAX_WAVEFRONT:
            problems.append(f"{which}: {w}x{h} px at render.resolution_scale {scn.render.resolution_scale:g} is "
                            f"{w * h} pixels; Dr.Jit renders at most 2^32 - 1 = {DRJIT_MAX_WAVEFRONT} per view")
    if problems:
        return problems
    need = render_memory_bytes(scn)
    have = available_memory_bytes() if available_bytes is None and memory else available_bytes
    if memory and have is not None and need > have:
        sizes = " and ".join(f"{which} {w}x{h} px" for which in ("stereo_camera", "sway_camera")
                             for w, h in [_pixels(scn, which)])
        problems.append(f"render: the render buffers need at least {_gib(need)} ({sizes}), more than the "
                        f"{_gib(have)} of memory available on this machine; lower the cameras' width_px/height_px "
                        f"or render.resolution_scale")
    return problems


def check_renderable(scenarios, *, memory: bool = True) -> None:
    """Raise :class:`~scenes.errors.ScenarioError` listing every scenario in ``scenarios`` that
    cannot render here (:func:`render_problems`); scenarios with the same camera sizes are checked once."""
    from scenes.errors import ScenarioError
    problems, seen = [], set()
    have = available_memory_bytes() if memory else None
    for scn in scenarios:
        size = (_pixels(scn, "stereo_camera"), _pixels(scn, "sway_camera"))
        if size in seen:
            continue
        seen.add(size)
        problems += [f"{scn.name}: {p}" for p in render_problems(scn, available_bytes=have, memory=memory)]
    if problems:
        raise ScenarioError(problems)


__all__ = ["available_memory_bytes", "render_memory_bytes", "render_problems", "check_renderable",
           "DRJIT_MAX_WAVEFRONT"]
