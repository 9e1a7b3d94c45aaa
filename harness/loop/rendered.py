"""The module under test in the closed loop: the sway camera's view of the current state, rendered.

:class:`ModuleSensor` is a sensor for :func:`harness.loop.run.run_loop`: at each sensor frame it asks
a frame source for the camera frame of the current :class:`scenes.crane_dynamics.CraneState`, runs
the module's ``measure`` on it and returns its reading stamped at the frame's exposure, with its
latency, so the loop hands it to the controller that much later. "No measurement" (a falsy
reading, or one of zero confidence: a number the module does not stand behind) is ``None``.

Latency [s]: exposure_s / 2 (the stamp is the middle of the exposure; the image exists at its
end) plus the wall time of ``measure`` on this frame (``latency_s = MEASURED_LATENCY``), or a fixed
``latency_s`` in place of both. The measured latency is the only thing in a loop run that is not
bit-for-bit repeatable (it moves a reading's arrival by whole control ticks when it crosses one);
a fixed latency makes the run repeat exactly (renders and camera noise are seeded).

:class:`HallSwayFrames` is the rendered frame source: one :class:`harness.render.hall.HallRenderer`
whose trolley, sway camera, rope, hook and payload move by parameter updates
(:func:`harness.render.sequence.set_crane_pose`); the loop's trolley x (0 at the start) maps to the
hall by :func:`harness.loop.spec.hall_start_x_m`; the lamps' flicker is averaged over the exposure
window; the radiance goes through the EMVA 1288 camera model (the experiment's ``sway_sensor``) to
DN, as :func:`harness.experiment.pipeline.sense_sway` does. One sub-frame per frame (no motion
blur): at 4 ms of exposure the hook moves < 1 mm on the lab crane.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

from harness import seeds
from harness.loop.run import SwayReading
from harness.loop.spec import MEASURED_LATENCY, LoopSection, hall_start_x_m
from sensors.common import Frame

__all__ = ["FrameRecord", "ModuleSensor", "HallSwayFrames", "rendered_sensor", "sway_module"]


@dataclass(frozen=True)
class FrameRecord:
    """What happened at one sensor frame: truth, the module's answer, and what each stage cost [s]."""

    timestamp_s: float
    sway_true_deg: float
    reading_deg: float          # NaN: no measurement
    reason: str                 # "" when measured; the NoMeasurement reason or "zero_confidence"
    latency_s: float            # handed to the loop (NaN when no measurement)
    frame_s: float              # making the frame (render + camera model), wall time
    measure_s: float            # the module's measure, wall time


class ModuleSensor:
    """A sway module read on frames of the current state (module docstring).

    ``frames(state, t_s, index) -> Frame`` (kept as ``self.frames``) makes frame ``index`` (0, 1, ...);
    ``records`` lists a :class:`FrameRecord` per frame. Build one per run (the module and the
    frame counter keep state).
    """

    def __init__(self, frames, module, *, exposure_s: float, latency_s: float = MEASURED_LATENCY):
        if not (latency_s == MEASURED_LATENCY or latency_s >= 0.0):
            raise ValueError(f"latency_s = {latency_s!r}; expected {MEASURED_LATENCY} (measured) or >= 0 s")
        self.frames = frames
        self._module = module
        self._exposure_s = float(exposure_s)
        self._latency_s = float(latency_s)
        self.records: list[FrameRecord] = []

    def __call__(self, state, t_s: float) -> SwayReading | None:
        t0 = time.perf_counter()
        frame = self.frames(state, t_s, len(self.records))
        t1 = time.perf_counter()
        r = self._module.measure(frame)
        t2 = time.perf_counter()
        measured = bool(r) and float(getattr(r, "confidence", 1.0)) > 0.0
        reason = "" if measured else (getattr(r, "reason", "") or "zero_confidence")
        latency = self._exposure_s / 2.0 + (t2 - t1) if self._latency_s == MEASURED_LATENCY else self._latency_s
        value = float(r.sway_deg) if measured else math.nan
        self.records.append(FrameRecord(t_s, state.sway_x_deg, value, reason,
                                        latency if measured else math.nan, t1 - t0, t2 - t1))
        return SwayReading(t_s, value, latency) if measured else None


class HallSwayFrames:
    """Frames of the sway camera rendered for the loop's state (module docstring).

    ``render_s`` / ``sense_s`` collect per-frame wall times of the render and the camera model.
    """

    def __init__(self, exp, section: LoopSection, renderer=None):
        from harness.camera.sensor import CameraSensor
        from harness.experiment.spec import camera_sensor_spec
        from harness.render.hall import HallRenderer
        scn = exp.scenario
        self._scn = scn
        self._renderer = renderer if renderer is not None else HallRenderer(scn)
        self._camera = CameraSensor(camera_sensor_spec(exp, "sway"))
        self._spp = section.spp
        self._x0_m = hall_start_x_m(scn, section)
        self._exposure_s = exp.sway_sensor.exposure_s
        self._bit_depth = exp.sway_sensor.bit_depth
        self.render_s: list[float] = []
        self.sense_s: list[float] = []

    def pose(self, state):
        """The hall's :class:`scenes.rig.CranePose` of a loop state."""
        from scenes.rig import CranePose
        return CranePose(trolley_x_m=self._x0_m + state.trolley_x_m,
                         bridge_y_m=self._scn.crane.bridge_y_m + state.bridge_y_m,
                         sway_x_deg=state.sway_x_deg, sway_y_deg=state.sway_y_deg,
                         rope_length_m=state.rope_length_m)

    def radiance(self, state, t_s: float, index: int):
        """Linear radiance (H, W, 3) of the sway camera at ``state``, exposed around ``t_s``."""
        from harness.render.sequence import set_crane_pose
        r = self._renderer
        r.set_exposure_window(t_s - self._exposure_s / 2.0, t_s + self._exposure_s / 2.0)
        set_crane_pose(r, self._scn, self.pose(state))
        return r.radiance("sway_camera", spp=self._spp, seed=seeds.render_seed(self._scn.seed, "loop.frame", index))

    def __call__(self, state, t_s: float, index: int) -> Frame:
        from harness.experiment.pipeline import sense
        t0 = time.perf_counter()
        rad = self.radiance(state, t_s, index)
        t1 = time.perf_counter()
        dn = sense(self._camera, rad, seed=seeds.render_seed(self._scn.seed, "loop.noise", index))
        self.render_s.append(t1 - t0)
        self.sense_s.append(time.perf_counter() - t1)
        return Frame(image=dn, timestamp_s=t_s, bit_depth=self._bit_depth)


def sway_module(exp):
    """The experiment's sway module, calibrated as :func:`harness.experiment.pipeline.sense_sway`
    calibrates it (the camera's black level, not 0)."""
    from harness.experiment.calibration import sway_calibration
    from harness.experiment.modules import build_module
    cal = replace(sway_calibration(exp.scenario), black_level_dn=exp.sway_sensor.black_level_dn)
    return build_module(exp.modules.sway, cal, mode=exp.modules.sway_mode, role="sway")


def rendered_sensor(exp, section: LoopSection, *, renderer=None) -> ModuleSensor:
    """The experiment's sway module on rendered frames of the loop's state."""
    return ModuleSensor(HallSwayFrames(exp, section, renderer), sway_module(exp),
                        exposure_s=exp.sway_sensor.exposure_s, latency_s=section.latency_s)
