"""The refined sway module in the loop on frames from the exact synthetic rope renderer.

``tests/sensors/rope_synth.py`` draws the paper-lab sway camera's view of a straight rope at a
known image angle, with an exact pixel integral of the lens-blurred rope and an EMVA-style sensor:
an oracle of the rendered image. The paper-lab sway camera's image plane is parallel to the x-z
sway plane, so a rope at sway_x θ through the pivot projects at image angle θ exactly, and the
module under test is calibrated as the harness calibrates it for paper-lab
(:func:`harness.experiment.calibration.sway_calibration`: same pivot and rope width as rope_synth).

Speed: only the module's region of interest (``roi_rows``) is drawn, the other rows are 0. The
refined module reads nothing outside its ROI; :func:`roi_only_is_equivalent` checks that on full
frames (bit-identical readings), which is what makes the ROI-only frames an honest stand-in.
"""
from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "sensors"))
import rope_synth as rs  # noqa: E402

from harness.experiment.calibration import sway_calibration  # noqa: E402
from harness.loop.rendered import ModuleSensor  # noqa: E402
from scenes.scenario import load_preset  # noqa: E402
from sensors.common import Frame  # noqa: E402
from sensors.sway import RopeSwaySensor  # noqa: E402


def calibration():
    return sway_calibration(load_preset("paper-lab"))


class SynthFrames:
    """``frames(state, t_s, index)``: rope_synth's frame of ``scene`` with the rope at state.sway_x_deg."""

    def __init__(self, scene: rs.RopeScene, roi_rows: tuple[int, int], seed: int):
        self.scene, self.roi_rows, self.seed = scene, roi_rows, seed

    def __call__(self, state, t_s: float, index: int) -> Frame:
        sc = self.scene
        r0, r1 = self.roi_rows
        wall = rs._blurred_wall(sc.height_px, sc.width_px, sc.wall_level, sc.vignetting, sc.wall_texture,
                                sc.wall_texture_px, sc.wall_seed, sc.column, sc.psf_sigma_px)[r0:r1]
        rope = replace(sc.rope, sway_deg=state.sway_x_deg, pivot_px=(sc.rope.pivot_px[0], sc.rope.pivot_px[1] - r0))
        img = rs._rope_over(rope, replace(sc, height_px=r1 - r0), wall)
        e = np.maximum(img, 0) * np.float32(sc.illuminance * sc.full_well_e)
        rng = np.random.default_rng([self.seed, index, 7])
        e = e + np.sqrt(e + np.float32(sc.read_noise_e ** 2)) * rng.standard_normal(e.shape, dtype=np.float32)
        full = (1 << sc.bit_depth) - 1
        dn = np.clip(e, 0, sc.full_well_e) * np.float32(full / sc.full_well_e)
        out = np.zeros((sc.height_px, sc.width_px), np.uint8)
        out[r0:r1] = np.clip(np.rint(dn), 0, full).astype(np.uint8)
        return Frame(out, timestamp_s=t_s, bit_depth=sc.bit_depth)


def synth_sensor(scene: rs.RopeScene, seed: int, *, latency_s: float) -> ModuleSensor:
    """The refined module on :class:`SynthFrames` (exposure 4 ms, as paper-lab's sway_sensor)."""
    cal = calibration()
    return ModuleSensor(SynthFrames(scene, cal.roi_rows, seed), RopeSwaySensor(cal, mode="refined"),
                        exposure_s=0.004, latency_s=latency_s)


def roi_only_is_equivalent(angles_deg, scene: rs.RopeScene) -> bool:
    """Whether the refined module reads a full rope_synth frame and the same frame with every row
    outside its ROI set to 0 identically (the premise of drawing the ROI only)."""
    cal = calibration()
    r0, r1 = cal.roi_rows
    for i, a in enumerate(angles_deg):
        full = rs.render(rs.at(replace(scene, seed=i), a))
        cut = np.zeros_like(full.image)
        cut[r0:r1] = full.image[r0:r1]
        m1, m2 = RopeSwaySensor(cal, mode="refined"), RopeSwaySensor(cal, mode="refined")
        a1, a2 = m1.measure(full), m2.measure(Frame(cut, timestamp_s=0.0, bit_depth=8))
        if not (a1 and a2 and a1.sway_deg == a2.sway_deg and a1.confidence == a2.confidence):
            return False
    return True
