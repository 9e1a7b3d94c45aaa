"""The virtual lux meter, and the target-illuminance mode that scales the lamps until it reads E.

A real lux meter measures the illuminance E on its cosine-corrected head. Mitsuba's
``irradiancemeter`` would be the direct analogue, but it is noisy and never sees point or spot
lights (delta lights cannot be hit by a sampled direction: ``shared/notes/mitsuba.md``). The meter
here is what a photometrist does with a luminance camera instead: a small Lambertian reference
patch of reflectance ρ lies on the work plane at P, and an orthographic camera looks straight at
it. A Lambertian surface under illuminance E has luminance L = ρ E / π, so::

    E = π Y / ρ            (Y = Rec. 709 luminance of the rendered RGB, in cd/m²)

which holds for every kind of light, delta or not, direct or interreflected.

================  ======  ==========================================================
constant          value   why
================  ======  ==========================================================
ρ                 1.0     largest signal; the patch is too small to light the room
patch side        20 mm   small against lamp distances, larger than the view
view side         10 mm   the camera sees only the patch, never its edges
lift              1 mm    above the work plane so it does not coincide with the floor
camera gap        10 mm   camera above the patch; in haze this path costs exp(-σt·0.01)
================  ======  ==========================================================

Sensors do not occlude in Mitsuba, so the camera does not shade the patch. When the scene's
sensors carry a medium (haze), the meter camera carries it too: it then reads the illuminance in
the haze, as a real meter would, less the 10 mm path (0.1 % at σt = 0.1/m).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from harness.errors import ScenarioError
from harness.render import adapter as render
from harness.render import integrators
from scenes import lighting
from scenes.haze import SENSOR_TYPES

REFERENCE_REFLECTANCE = 1.0
PATCH_SIDE_M = 0.02
VIEW_SIDE_M = 0.01
LIFT_M = 1e-3
CAMERA_GAP_M = 0.01
FILM_PX = 4
DEFAULT_SPP = 4096
METER_SENSOR_KEY = "luxmeter_sensor"
METER_PATCH_KEY = "luxmeter_patch"

_EMITTER_TYPES = frozenset({"point", "spot", "directional", "constant", "envmap", "area", "projector",
                            "directionalarea", "sunsky"})


@dataclass(frozen=True)
class LuxReading:
    """One lux meter reading: illuminance at a point on a plane, with its Monte Carlo error.

    ===================  ====  =====================================================
    field                unit  meaning
    ===================  ====  =====================================================
    ``illuminance_lux``  lx    E = π Y / ρ, the mean over the meter's pixels
    ``stderr_lux``       lx    standard error of that mean (pixel spread / √n)
    ``point_m``          m     P, where the patch lies
    ``normal``           -     the patch normal (unit)
    ``spp``, ``seed``    -     render settings of the reading
    ===================  ====  =====================================================
    """

    illuminance_lux: float
    stderr_lux: float
    point_m: tuple[float, float, float]
    normal: tuple[float, float, float]
    spp: int
    seed: int


@dataclass(frozen=True)
class TargetIlluminance:
    """The result of the target mode: the lamp scale that makes the meter at P read the target.

    ==================  ====  ==========================================================
    field               unit  meaning
    ==================  ====  ==========================================================
    ``target_lux``      lx    E asked for by the scenario
    ``lamp_scale``      1     common factor on all lamps' rated output that gives E
    ``lamps_lux``       lx    what the lamps alone give at P at scale 1
    ``fixed_lux``       lx    what everything else (daylight, other emitters) gives at P
    ``point_m``         m     P
    ==================  ====  ==========================================================
    """

    target_lux: float
    lamp_scale: float
    lamps_lux: float
    fixed_lux: float
    point_m: tuple[float, float, float]


def illuminance_from_luminance(luminance_cd_m2, *, reflectance: float = REFERENCE_REFLECTANCE):
    """E [lx] on a Lambertian surface of reflectance ρ that shows luminance Y [cd/m²]: π Y / ρ."""
    if not 0.0 < reflectance <= 1.0:
        raise ValueError(f"reflectance must lie in (0, 1], got {reflectance!r}")
    return np.pi * np.asarray(luminance_cd_m2, float) / reflectance


def _unit(v, what: str) -> np.ndarray:
    a = np.asarray(v, float)
    n = float(np.linalg.norm(a))
    if a.shape != (3,) or not math.isfinite(n) or n == 0.0:
        raise ValueError(f"{what} must be three finite numbers, not all zero; got {v!r}")
    return a / n


def _frame(origin: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Right-handed to_world with local +z along ``z`` at ``origin``."""
    ref = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, origin
    return m


def _is_sensor(v) -> bool:
    return isinstance(v, dict) and v.get("type") in SENSOR_TYPES


def meter_scene(scene: dict, *, point_m, normal=(0.0, 0.0, 1.0),
                reflectance: float = REFERENCE_REFLECTANCE) -> dict:
    """``scene`` with its sensors replaced by the lux meter (reference patch + orthographic camera).

    ============  ====  ========  =================================================
    parameter     unit  range     meaning
    ============  ====  ========  =================================================
    point_m       m     -         P, the measuring point on the work plane
    normal        -     non-zero  the plane's normal at P; the patch faces it
    reflectance   1     (0, 1]    ρ of the grey Lambertian reference patch
    ============  ====  ========  =================================================
    """
    p = np.asarray(point_m, float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"point_m must be three finite numbers, got {point_m!r}")
    n = _unit(normal, "normal")
    if not 0.0 < reflectance <= 1.0:
        raise ValueError(f"reflectance must lie in (0, 1], got {reflectance!r}")
    for key in (METER_SENSOR_KEY, METER_PATCH_KEY):
        if key in scene:
            raise ValueError(f"the scene already has an entry {key!r}, which the lux meter needs")
    media = [v["medium"] for v in scene.values() if _is_sensor(v) and "medium" in v]
    out = {k: v for k, v in scene.items() if not _is_sensor(v)}
    patch_centre = p + LIFT_M * n
    out[METER_PATCH_KEY] = {
        "type": "rectangle",
        "to_world": _frame(patch_centre, n) @ np.diag([PATCH_SIDE_M / 2, PATCH_SIDE_M / 2, 1.0, 1.0]),
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [reflectance] * 3}},
    }
    sensor = {
        "type": "orthographic",
        # looks along -n at the patch; the view is VIEW_SIDE_M wide, inside the patch
        "to_world": _frame(patch_centre + CAMERA_GAP_M * n, -n) @ np.diag([VIEW_SIDE_M / 2, VIEW_SIDE_M / 2, 1.0, 1.0]),
        "near_clip": CAMERA_GAP_M / 10.0,
        "sampler": {"type": "independent"},
        "film": {"type": "hdrfilm", "width": FILM_PX, "height": FILM_PX, "pixel_format": "rgb",
                 "rfilter": {"type": "box"}},
    }
    if media:
        sensor["medium"] = copy.deepcopy(media[0])
    out[METER_SENSOR_KEY] = sensor
    return out


def read_illuminance(scene: dict, *, point_m, normal=(0.0, 0.0, 1.0), spp: int = DEFAULT_SPP,
                     seed: int = 0, reflectance: float = REFERENCE_REFLECTANCE) -> LuxReading:
    """Render the lux meter at P in ``scene`` and return its reading (see :func:`meter_scene`).

    ``spp`` samples per meter pixel; direct light from point and spot lamps is noise-free, area
    lamps, daylight and interreflections need thousands for a 1 % reading (16 pixels x 4096 spp
    take about 0.1 s in a small room).
    """
    d = meter_scene(scene, point_m=point_m, normal=normal, reflectance=reflectance)
    s = render.load_scene(d)
    # The meter is the scene's only sensor; it renders like the hall does (harness.render.integrators).
    img = render.render(s, spp=spp, seed=seed, sensor=0,
                        integrator=integrators.for_scene(s, d.get("integrator", {})))
    del s
    y = img[..., :3] @ np.asarray(lighting.LUMINANCE_WEIGHTS)
    e = illuminance_from_luminance(y, reflectance=reflectance).ravel()
    n = _unit(normal, "normal")
    return LuxReading(illuminance_lux=float(e.mean()),
                      stderr_lux=float(e.std(ddof=1) / math.sqrt(e.size)),
                      point_m=tuple(float(c) for c in point_m), normal=tuple(float(c) for c in n),
                      spp=int(spp), seed=int(seed))


def _has_other_lights(scene: dict, own_keys: set[str]) -> bool:
    """Does the scene hold emitters besides the lamps (daylight, emissive shapes, ...)?"""
    for k, v in scene.items():
        if k in own_keys or not isinstance(v, dict):
            continue
        if v.get("type") in _EMITTER_TYPES or "emitter" in v:
            return True
    return False


def _with_lights(scene: dict, spec: lighting.LightingSpec, lamp_scale: float) -> dict:
    out = {k: v for k, v in scene.items() if k not in set(lighting.emitter_keys(spec))}
    out.update(lighting.emitters(spec, lamp_scale=lamp_scale))
    return out


def solve_lamp_scale(scene: dict, spec: lighting.LightingSpec, *, spp: int = DEFAULT_SPP,
                     seed: int = 0) -> TargetIlluminance:
    """The common lamp factor k with which the meter at ``spec.target_point_m`` reads the target.

    Light is linear in the lamps' output, so E(k) = k E_lamps + E_fixed, where E_fixed is what
    daylight and any other emitter give. Two readings (lamps at scale 1, lamps at scale 0, which
    keeps the lamps' geometry) give both terms; one suffices when nothing else emits. The lamps
    keep their ratios: dimming and failures stay as the scenario has them.
    """
    if spec.target_illuminance_lux is None:
        raise ScenarioError("lighting.target_illuminance_lux is not set; there is no target to solve for")
    where = dict(point_m=spec.target_point_m, normal=spec.target_normal, spp=spp)
    full = read_illuminance(_with_lights(scene, spec, 1.0), seed=seed, **where).illuminance_lux
    lamp_keys = {lighting.lamp_key(lamp, i) for i, lamp in enumerate(spec.lamps)}
    fixed = 0.0
    if spec.daylight.enabled or _has_other_lights(scene, lamp_keys):
        fixed = read_illuminance(_with_lights(scene, spec, 0.0), seed=seed + 1, **where).illuminance_lux
    lamps = full - fixed
    target = float(spec.target_illuminance_lux)
    p = tuple(float(c) for c in spec.target_point_m)
    if not lamps > 0.0:
        raise ScenarioError(f"lighting: no lamp lights the target point {p} (all failed, dimmed to 0 "
                            "or occluded), so target_illuminance_lux cannot be reached")
    if fixed > target:
        raise ScenarioError(f"lighting: daylight and other emitters alone give {fixed:.1f} lx at {p}, "
                            f"more than target_illuminance_lux={target:g}")
    return TargetIlluminance(target_lux=target, lamp_scale=(target - fixed) / lamps, lamps_lux=lamps,
                             fixed_lux=fixed, point_m=p)


def apply_target_illuminance(scene: dict, spec: lighting.LightingSpec, *, spp: int = DEFAULT_SPP,
                             seed: int = 0) -> tuple[dict, TargetIlluminance | None]:
    """``scene`` with the spec's lights at the scale that meets its target (or as rated if none).

    Returns the new scene dict (lamp, sun and sky entries replaced) and the solution, which the
    manifest records and sequences pass on as ``lamp_scale`` to
    :func:`scenes.lighting.frame_parameters`. Without a target: the lights at scale 1 and ``None``.
    """
    if spec.target_illuminance_lux is None:
        return _with_lights(scene, spec, 1.0), None
    sol = solve_lamp_scale(scene, spec, spp=spp, seed=seed)
    return _with_lights(scene, spec, sol.lamp_scale), sol


__all__ = ["REFERENCE_REFLECTANCE", "LuxReading", "TargetIlluminance", "illuminance_from_luminance",
           "meter_scene", "read_illuminance", "solve_lamp_scale", "apply_target_illuminance"]
