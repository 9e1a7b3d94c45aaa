"""The hall renderer: one loaded hall scene whose cameras and rope move by parameter updates, with its
exact truth pass and the lux meter's lamp scale (the lux meter sits below it: no import cycle)."""
from __future__ import annotations

import numpy as np

from harness.render import backend, distortion, integrators
from harness.render.adapter import ShapeMover, load_scene, render, to_mitsuba_dict
from harness.render.luxmeter import apply_target_illuminance
from scenes import lighting
from scenes.camera import mitsuba_sensor
from scenes.hall import scene_dict
from scenes.rig import camera_pose, camera_spec, reference_pose


class HallRenderer:
    """One loaded hall scene whose cameras (and later the rope) move by parameter updates.

    Moving a camera through ``mi.traverse`` reuses the compiled kernels; rebuilding the scene per
    view would recompile (mitsuba.md). The truth pass uses its own exact sensor per camera (one
    un-jittered sample at each pixel centre, box filter) and the ``aov`` integrator.
    """

    def __init__(self, scn, pose=None):
        mi = backend.mitsuba()
        dr = backend.drjit()
        self.scn = scn
        pose = pose or reference_pose(scn)
        d = scene_dict(scn, pose)
        # Target-illuminance mode: a lux meter in this very scene sets the common lamp scale.
        d, self.illuminance_solution = apply_target_illuminance(d, scn.lighting, seed=0)
        self.lamp_scale = 1.0 if self.illuminance_solution is None else self.illuminance_solution.lamp_scale
        self._lighting = lighting
        self.scene = load_scene(d)
        self.integrator = integrators.for_scene(self.scene, d.get("integrator", {}))
        self.params = mi.traverse(self.scene)
        self._mover = ShapeMover(d, self.params)
        self.object_names = [s.id() for s in self.scene.shapes()]
        # The aov's shape_index is the shape's registry id in JIT variants, not its list index.
        self._registry_to_object = {}
        for i, s in enumerate(self.scene.shapes()):
            rid = int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(s))[0])
            self._registry_to_object[rid] = i + 1
        self._aov = mi.load_dict({"type": "aov", "aovs": "pos:position,sid:shape_index"})
        self._truth_sensor = {}
        self._truth_params = {}
        self._pose = {}
        for which in ("stereo_camera", "sway_camera"):
            spec = camera_spec(scn, which)
            cp = camera_pose(scn, which, pose)
            sd = mitsuba_sensor(spec, cp, exact=True, pixel_format="rgba")
            sensor = mi.load_dict(to_mitsuba_dict(sd))
            self._truth_sensor[which] = sensor
            self._truth_params[which] = mi.traverse(sensor)
            self._pose[which] = cp
        self._sensor_index = {"stereo_camera": 0, "sway_camera": 1}

    @property
    def integrator_name(self) -> str:
        """What renders the radiance, for manifests: ``DiffusePath[...]`` or the scene's own plug-in."""
        if self.integrator is not None:
            return self.integrator.to_string()
        return " ".join(str(self.scene.integrator()).split())

    def set_exposure_window(self, start_s: float, end_s: float) -> None:
        """Relight the lamps with their flicker averaged over one exposure window."""
        values = self._lighting.frame_parameters(self.scn.lighting, (start_s, end_s), lamp_scale=self.lamp_scale)
        mi = backend.mitsuba()
        for k, v in values.items():
            self.params[k] = mi.Color3f(v)
        self.params.update()

    def camera_pose(self, which: str):
        return self._pose[which]

    def set_camera_pose(self, which: str, pose) -> None:
        mi = backend.mitsuba()
        M = mi.Transform4f(pose.to_world().tolist())
        self.params[f"{which}.to_world"] = M
        self.params.update()
        self._truth_params[which]["to_world"] = M
        self._truth_params[which].update()
        self._pose[which] = pose

    def set_shape_transforms(self, transforms: dict[str, np.ndarray]) -> None:
        """Move shapes by parameter updates (:class:`harness.render.adapter.ShapeMover`)."""
        self._mover.move(transforms)

    def radiance(self, which: str, *, spp: int, seed: int) -> np.ndarray:
        """Linear radiance (H, W, 3) float32 of one camera (through its lens distortion, if any)."""
        spec = camera_spec(self.scn, which)
        if spec.has_distortion:
            medium = self.scene.sensors()[self._sensor_index[which]].get_medium()
            return distortion.render(self.scene, self.integrator, spec, self._pose[which], spp=spp, seed=seed,
                                     medium=medium)
        return render(self.scene, spp=spp, seed=seed, sensor=self._sensor_index[which],
                      integrator=self.integrator)

    def truth(self, which: str) -> tuple[np.ndarray, np.ndarray]:
        """(world position [m] (H, W, 3) float64, object id (H, W) int32, 0 = nothing hit), at the
        pixel centres (of the distorted grid, for a camera with lens distortion)."""
        spec = camera_spec(self.scn, which)
        if spec.has_distortion:
            pos, rid = distortion.truth(self.scene, spec, self._pose[which])
            return pos, self._object_ids(rid)
        mi = backend.mitsuba()
        dr = backend.drjit()
        img = mi.render(self.scene, sensor=self._truth_sensor[which], integrator=self._aov, spp=1, seed=0)
        a = np.array(img, dtype=np.float64)
        dr.sync_thread()
        return a[..., :3], self._object_ids(np.rint(a[..., 3]).astype(np.int64))

    def _object_ids(self, rid: np.ndarray) -> np.ndarray:
        """Shape registry ids -> object ids (1-based index in ``object_names``; 0 = nothing hit)."""
        lut_keys = np.array(sorted(self._registry_to_object), dtype=np.int64)
        lut_vals = np.array([self._registry_to_object[k] for k in lut_keys], dtype=np.int32)
        pos = np.searchsorted(lut_keys, rid)
        pos = np.clip(pos, 0, len(lut_keys) - 1)
        return np.where(lut_keys[pos] == rid, lut_vals[pos], 0).astype(np.int32)
