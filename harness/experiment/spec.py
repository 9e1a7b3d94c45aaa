"""An experiment: the scenario (what is rendered) plus what is not rendered — the cameras'
sensor electronics and the modules under test. One TOML file holds both; validation is one pass.

The split is what makes the render cache work: :func:`render_key` hashes only what changes the
rendered radiance and truth, so a change to sensor physics or to a module under test re-uses the
renders and only re-senses and re-scores.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, fields
from pathlib import Path

from harness.camera.sensor import CameraSensorSpec
from harness.loop.spec import LoopSection
from scenes.errors import ScenarioError
from scenes.scenario import (
    NON_SCENE_SECTIONS,
    Scenario,
    _read_toml,
    check_feasible,
    merged_mapping,
)
from scenes.spec import build, param, to_dict


@dataclass(frozen=True, kw_only=True)
class ModulesSpec:
    """The modules under test, by import path ``package.module:Factory``.

    A factory is called as ``Factory(calibration, mode=mode)`` and must return an object with the
    sensor contract's ``measure`` method (``sensors.stereo.StereoSensor``,
    ``sensors.sway.SwaySensor``).
    """

    stereo: str = param("sensors.stereo:MotionStereo", doc="stereo module factory")
    stereo_mode: str = param("refined", doc="passed as mode= to the stereo factory")
    sway: str = param("sensors.sway:RopeSwaySensor", doc="sway module factory")
    sway_mode: str = param("refined", doc="passed as mode= to the sway factory")

    def __post_init__(self):
        for name in ("stereo", "sway"):
            v = getattr(self, name)
            mod, _, attr = v.partition(":")
            if not mod or not attr:
                raise ValueError(f"modules.{name} = {v!r} is not an import path 'package.module:Factory'")


@dataclass(frozen=True, kw_only=True)
class ExtrasSpec:
    """The experiment's non-rendered sections (validated with the scenario in one pass)."""

    stereo_sensor: CameraSensorSpec = param(CameraSensorSpec(), doc="stereo camera electronics (EMVA 1288)")
    sway_sensor: CameraSensorSpec = param(CameraSensorSpec(), doc="sway camera electronics (EMVA 1288)")
    modules: ModulesSpec = param(ModulesSpec(), doc="modules under test")
    loop: LoopSection | None = param(None, doc="closed-loop anti-sway move (harness.loop.spec); absent: none")


@dataclass(frozen=True)
class Experiment:
    """A scenario and what is not rendered. ``loop`` is None unless the file has a ``[loop]``
    section; :meth:`to_dict` (hence every spec hash) then leaves it out, so experiments without
    one keep the ids they had before the loop existed."""

    scenario: Scenario
    stereo_sensor: CameraSensorSpec
    sway_sensor: CameraSensorSpec
    modules: ModulesSpec
    loop: LoopSection | None = None

    def to_dict(self) -> dict:
        d = {**to_dict(self.scenario), "stereo_sensor": to_dict(self.stereo_sensor),
             "sway_sensor": to_dict(self.sway_sensor), "modules": to_dict(self.modules)}
        if self.loop is not None:
            d["loop"] = to_dict(self.loop)
        return d


_EXTRA_KEYS = {f.name for f in fields(ExtrasSpec)}
assert _EXTRA_KEYS == NON_SCENE_SECTIONS, "keep scenes.scenario.NON_SCENE_SECTIONS in step with ExtrasSpec"


def experiment_from_mapping(data: dict, *, source: str | None = None, overrides=(), base_dir=None) -> Experiment:
    merged = merged_mapping(data, source=source, overrides=list(overrides), base_dir=base_dir)
    scene_part = {k: v for k, v in merged.items() if k not in _EXTRA_KEYS}
    extra_part = {k: v for k, v in merged.items() if k in _EXTRA_KEYS}
    problems: list[str] = []
    scn = extras = None
    try:
        scn = build(Scenario, scene_part)
    except ScenarioError as exc:
        # The scenario does not know the extra sections; say so in its unknown-key messages.
        problems += [p.replace("known keys of the top level: ", "known keys of the top level: "
                               + ", ".join(sorted(_EXTRA_KEYS)) + ", ") for p in exc.problems]
    try:
        extras = build(ExtrasSpec, extra_part)
    except ScenarioError as exc:
        problems += exc.problems
    if problems:
        raise ScenarioError(problems, source=source)
    for which in ("stereo", "sway"):
        cam = getattr(scn, f"{which}_camera").camera
        sensor: CameraSensorSpec = getattr(extras, f"{which}_sensor")
        if (sensor.width_px, sensor.height_px) != (cam.width_px, cam.height_px) or \
                abs(sensor.pitch_um - cam.pixel_pitch_um) > 1e-9:
            problems.append(f"{which}_sensor: {sensor.width_px}x{sensor.height_px} px at {sensor.pitch_um} um "
                            f"does not match {which}_camera.camera ({cam.width_px}x{cam.height_px} px at "
                            f"{cam.pixel_pitch_um} um); set both")
    if problems:
        raise ScenarioError(problems, source=source)
    check_feasible(scn, source=source)
    return Experiment(scn, extras.stereo_sensor, extras.sway_sensor, extras.modules, extras.loop)


def camera_sensor_spec(exp: Experiment, which: str) -> CameraSensorSpec:
    """The camera electronics of ``"stereo"`` or ``"sway"`` at the render resolution.

    With ``render.resolution_scale`` != 1 (fast tests) the same lens images onto fewer, bigger
    pixels, so the sensor gets the scaled pixel count and pitch (and a bigger pixel area).
    """
    from dataclasses import replace

    from scenes.rig import camera_spec
    spec: CameraSensorSpec = getattr(exp, f"{which}_sensor")
    cam = camera_spec(exp.scenario, f"{which}_camera")
    if (cam.width_px, cam.height_px) == (spec.width_px, spec.height_px):
        return spec
    lens = spec.lens
    if lens.principal_point_px is not None:
        lens = replace(lens, principal_point_px=(cam.cx_px, cam.cy_px))
    return replace(spec, width_px=cam.width_px, height_px=cam.height_px, pitch_um=cam.pixel_pitch_um, lens=lens)


def load_experiment(path: str | Path, *, overrides=()) -> Experiment:
    """Read, merge over the preset, apply overrides, validate everything. Writes nothing."""
    path = Path(path)
    return experiment_from_mapping(_read_toml(path), source=str(path), overrides=overrides,
                                   base_dir=path.resolve().parent)


def render_relevant(exp: Experiment) -> dict:
    """What the rendered radiance and truth depend on.

    The scenario, and a camera's exposure only where it changes the render: flicker integrates
    over the exposure window, and the sway frames' motion blur spans it. With no flicker and one
    sub-frame per frame, an exposure change only scales photons, so the renders are re-used
    (the frame's timestamp moves with the exposure's middle; the cached truth keeps the image's).
    """
    scn = exp.scenario
    d = to_dict(scn)
    d.pop("name", None)
    d.pop("downlook", None)  # the 2-axis rig renders in its own scene (harness.render.downlook)
    flicker = scn.lighting.flicker.modulation_depth > 0
    out = {"scenario": d}
    if flicker or scn.sway_sequence.timing.blur_samples > 1:
        out["sway_exposure_s"] = exp.sway_sensor.exposure_s
    if flicker:
        out["stereo_exposure_s"] = exp.stereo_sensor.exposure_s
    return out


def render_key(exp: Experiment) -> str:
    """Content address of an experiment's renders: the render-relevant spec, the digest of the code that
    renders it (:func:`harness.provenance.render_code_digest`) and the renderer's versions."""
    import importlib.metadata as md

    from harness.provenance import render_code_digest
    payload = {"spec": render_relevant(exp), "render_code": render_code_digest(),
               "mitsuba": md.version("mitsuba"), "drjit": md.version("drjit")}
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:32]
