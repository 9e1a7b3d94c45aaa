"""The scenario: everything that describes one crane-hall experiment, validated, in metres.

A scenario file names a preset (``scenes/presets/<name>.toml``) and overrides any of its keys; the
merged mapping is validated into :class:`Scenario` in one pass (see :mod:`scenes.spec`). Geometry
has no built-in defaults: the preset is its single source of truth. Conditions (noise, rotation)
default to "off".

Crane-world frame: x along the trolley travel (the bridge girders), y along the bridge travel (the
runway), z up; the origin is the floor corner of the hall.
"""
from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from scenes.camera import CameraSpec
from scenes.errors import ScenarioError
from scenes.downlook import DownlookSpec
from scenes.haze import HazeSpec
from scenes.lighting import LightingSpec
from scenes.motion import FrameTimingSpec, TrapezoidalMoveSpec
from scenes.objects import ObjectsSpec
from scenes.spec import build, param

PRESET_DIR = Path(__file__).parent / "presets"
#: Camera presets (``[stereo_camera] model = "<name>"``): ``presets/cameras/<name>.toml``.
CAMERA_DIR = PRESET_DIR / "cameras"
MOUNTED_CAMERAS = ("stereo_camera", "sway_camera")

Vec3 = tuple[float, float, float]
Vec2 = tuple[float, float]


@dataclass(frozen=True, kw_only=True)
class HallSpec:
    """The hall shell: floor, four walls and ceiling, with seeded procedural textures."""

    size_m: Vec3 = param(unit="m", doc="inner size along x, y, z")
    floor_albedo: float = param(unit="1", range=(0.0, 1.0), doc="mean diffuse reflectance of the concrete floor")
    wall_albedo: Vec3 = param(unit="1", range=(0.0, 1.0), doc="linear RGB reflectance of the painted walls")
    ceiling_albedo: float = param(unit="1", range=(0.0, 1.0), doc="diffuse reflectance of the ceiling")
    texture_contrast: float = param(0.35, unit="1", range=(0.0, 1.0), doc="relative texture amplitude")
    texture_seed: int = param(0, range=(0, 2**31 - 1), doc="seed of every procedural texture")

    def __post_init__(self):
        if min(self.size_m) <= 0:
            raise ValueError(f"hall.size_m must be positive on every axis, got {self.size_m}")


@dataclass(frozen=True, kw_only=True)
class CraneSpec:
    """Runway, double-girder bridge and trolley; the trolley and bridge positions of the reference pose."""

    runway_height_m: float = param(unit="m", gt=0.0, doc="top of the runway beams above the floor")
    runway_inset_m: float = param(unit="m", range=(0.0, None), doc="runway beam centre from the x walls")
    runway_beam_m: Vec2 = param(unit="m", gt=0.0, doc="runway beam cross-section (width, height)")
    girder_spacing_m: float = param(unit="m", gt=0.0, doc="centre distance of the two bridge girders")
    girder_m: Vec2 = param(unit="m", gt=0.0, doc="bridge girder cross-section (width along y, height)")
    trolley_size_m: Vec3 = param(unit="m", gt=0.0, doc="trolley frame size along x, y, z")
    trolley_x_m: float = param(unit="m", doc="trolley position (centre) in the reference pose")
    bridge_y_m: float = param(unit="m", doc="bridge position (girder pair centre) in the reference pose")
    steel_albedo: Vec3 = param(unit="1", range=(0.0, 1.0), doc="linear RGB reflectance of the painted steel")

    @property
    def trolley_bottom_z_m(self) -> float:
        return self.runway_height_m + self.girder_m[1]


@dataclass(frozen=True, kw_only=True)
class MountedCameraSpec:
    """A camera fixed to the trolley: intrinsics, where it sits and where it looks."""

    model: str | None = param(None, doc="camera preset presets/cameras/<model>.toml merged under camera (record)")
    camera: CameraSpec = param(CameraSpec(), doc="intrinsics")
    offset_m: Vec3 = param(unit="m", doc="camera centre relative to the trolley's bottom centre (crane axes)")
    forward: Vec3 = param(doc="optical axis direction in crane axes")
    image_down: Vec3 = param(doc="direction of the image's +v (down) axis in crane axes (perpendicular to forward)")
    tilt_deg: Vec3 = param((0.0, 0.0, 0.0), unit="deg", range=(-90.0, 90.0),
                           doc="mount tilt about the camera's own x (image right), y (image down), z (optical axis), in that order")


@dataclass(frozen=True, kw_only=True)
class MarkerSpec:
    """One checkerboard marker, facing the stereo camera in the reference pose; placed by exactly one of:

    * ``image_target_px`` + ``range_m``: on the ray through that full-resolution pixel, at that range;
    * ``image_target_frac`` + ``range_m``: the same with the pixel as fractions of the image's
      width and height (survives a change of camera or resolution);
    * ``centre_m``: the board centre's position in the hall (its range follows).
    """

    range_m: float | None = param(None, unit="m", gt=0.0, doc="distance from the camera centre to the board centre")
    image_target_px: Vec2 | None = param(None, unit="px", doc="pixel (u, v) where the board centre appears in the first view")
    image_target_frac: Vec2 | None = param(None, unit="1", range=(0.0, 1.0),
                                           doc="that pixel as fractions (u / width, v / height) of the image")
    centre_m: Vec3 | None = param(None, unit="m", doc="board centre in the hall, instead of a pixel and range")

    def __post_init__(self):
        given = [k for k in ("image_target_px", "image_target_frac", "centre_m") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of image_target_px, image_target_frac, centre_m; got "
                             + (", ".join(given) or "none"))
        if (self.range_m is None) != (given[0] == "centre_m"):
            raise ValueError("range_m goes with image_target_px or image_target_frac, not with centre_m")


@dataclass(frozen=True, kw_only=True)
class MarkerBoardSpec:
    """What all markers share: the checkerboard and its pedestal."""

    square_m: float = param(unit="m", gt=0.0, doc="checker square edge")
    # Three squares each way at least: two rows and two columns of inner corners (a single row is no
    # checkerboard to find, OpenCV's detector needs a grid, nor a plane to fit the board's range on).
    squares: tuple[int, int] = param(range=(3, 1000), doc="squares along the board's x and y (>= 3 each)")
    margin_squares: float = param(1.0, range=(0.0, 10.0), doc="white margin around the pattern, in squares")
    pedestal_m: Vec2 = param(unit="m", gt=0.0, doc="pedestal cross-section under each board")
    black_albedo: float = param(0.04, range=(0.0, 1.0))
    white_albedo: float = param(0.8, range=(0.0, 1.0))
    markers: tuple[MarkerSpec, ...] = param(doc="the markers, numbered from 1 in this order")

    def __post_init__(self):
        if not self.markers:
            raise ValueError("markers.markers is empty; a scene needs at least one marker")

    @property
    def board_size_m(self) -> Vec2:
        m = 2 * self.margin_squares
        return ((self.squares[0] + m) * self.square_m, (self.squares[1] + m) * self.square_m)


@dataclass(frozen=True, kw_only=True)
class StaffSpec:
    """The levelling staff on the floor, with black/white graduation bands, lying along x."""

    centre_m: Vec2 = param(unit="m", doc="centre (x, y) on the floor")
    length_m: float = param(unit="m", gt=0.0)
    width_m: float = param(unit="m", gt=0.0)
    graduation_m: float = param(unit="m", gt=0.0, doc="length of one black or white band")
    thickness_m: float = param(0.004, unit="m", gt=0.0)


@dataclass(frozen=True, kw_only=True)
class RopeSpec:
    """Hoist rope hanging from the trolley's bottom centre, hook and payload; its still pose."""

    length_m: float = param(unit="m", gt=0.0, doc="pivot to hook")
    diameter_m: float = param(unit="m", gt=0.0)
    albedo: float = param(0.06, range=(0.0, 1.0), doc="dark steel wire rope")
    hook_m: Vec3 = param(unit="m", gt=0.0, doc="hook block size")
    payload_m: Vec3 = param(unit="m", gt=0.0, doc="payload box size")
    payload_albedo: Vec3 = param((0.3, 0.3, 0.32), range=(0.0, 1.0))
    sway_x_deg: float = param(0.0, unit="deg", range=(-60.0, 60.0), doc="sway in the x-z plane, + toward +x")
    sway_y_deg: float = param(0.0, unit="deg", range=(-60.0, 60.0), doc="sway in the y-z plane, + toward +y")


@dataclass(frozen=True, kw_only=True)
class EncoderSpec:
    """Incremental encoders (paper Tab. 1): resolution per count, noise and slip."""

    trolley_m_per_count: float = param(3.14e-4, unit="m", gt=0.0)
    bridge_m_per_count: float = param(7.85e-4, unit="m", gt=0.0)
    hoist_m_per_count: float = param(4.19e-4, unit="m", gt=0.0)
    count_noise_sigma: float = param(0.0, unit="count", range=(0.0, 100.0), doc="Gaussian jitter, rounded")
    slip_fraction: float = param(0.0, unit="1", range=(-0.1, 0.1), doc="distance lost to wheel slip")


@dataclass(frozen=True, kw_only=True)
class StereoCaptureSpec:
    """Two snapshots while the trolley (or the bridge) moves by ``baseline_m``; the other axis stands.

    The baseline has no fixed cap: the feasibility checks require every marker inside both views.
    ``min_mapping_depth_m`` is the closest surface the workspace map must resolve; with the
    baseline it sets the matcher's disparity search, ``ceil(fx B / z_min / 16) * 16`` levels.
    """

    baseline_m: float = param(unit="m", gt=0.0, range=(None, 20.0))
    axis: Literal["trolley", "bridge"] = param("trolley", doc="the axis that moves between the shots")
    trolley_start_offset_m: float = param(0.0, unit="m", range=(-50.0, 50.0),
                                          doc="first shot's position along stereo.axis relative to the reference pose")
    min_mapping_depth_m: float = param(1.1, unit="m", gt=0.0, range=(None, 1000.0),
                                       doc="closest depth the disparity search covers (paper-lab: 32 levels)")
    time_between_shots_s: float = param(0.5, unit="s", gt=0.0)
    rotation_mrad: Vec3 = param((0.0, 0.0, 0.0), unit="mrad", range=(-50.0, 50.0),
                                doc="rotation of the second shot in the camera frame (rail imperfections)")
    rotation_sigma_mrad: float = param(0.0, unit="mrad", range=(0.0, 50.0),
                                       doc="random extra rotation per axis, drawn from the seed")


@dataclass(frozen=True, kw_only=True)
class SwaySequenceSpec:
    """The sway camera's frame sequence: frame timing and how the payload moves (paper §3).

    The pendulum starts from the scenario's rope length and the trolley/bridge reference pose; the
    exposure window of each frame comes from the sway camera's exposure (motion blur, flicker).
    """

    timing: FrameTimingSpec = param(FrameTimingSpec(), doc="frame rate, frame count, blur sub-samples")
    damping_ratio: float = param(0.002, unit="1", range=(0.0, 1.0), doc="rope damping ζ (tiny for ropes)")
    initial_sway_x_deg: float = param(0.0, unit="deg", range=(-60.0, 60.0), doc="free sway start (Fig. 7)")
    initial_sway_y_deg: float = param(0.0, unit="deg", range=(-60.0, 60.0))
    initial_rate_x_deg_s: float = param(0.0, unit="deg/s", range=(-1000.0, 1000.0))
    initial_rate_y_deg_s: float = param(0.0, unit="deg/s", range=(-1000.0, 1000.0))
    trolley_moves: tuple[TrapezoidalMoveSpec, ...] = param((), doc="trapezoidal trolley moves")
    bridge_moves: tuple[TrapezoidalMoveSpec, ...] = param((), doc="trapezoidal bridge moves")
    hoist_moves: tuple[TrapezoidalMoveSpec, ...] = param((), doc="rope length changes (+ = longer)")


@dataclass(frozen=True, kw_only=True)
class RenderSpec:
    """How the radiance is rendered."""

    spp: int = param(64, range=(1, 65536), doc="samples per pixel")
    # Direct light by default: one bounce of interreflection adds about 8 % of the paper-lab
    # stereo view's mean radiance but doubles the render time and brings path-tracing noise
    # above the camera's own (README, "Render adequacy"); set 3 for it.
    max_depth: int = param(2, range=(1, 64), doc="path length limit (2 = direct light only, 3 = one bounce)")
    resolution_scale: float = param(1.0, range=(0.05, 4.0), doc="pixels per side x this (lens unchanged; tests)")


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One experiment in the crane hall."""

    name: str = param(doc="scenario name")
    seed: int = param(0, range=(0, 2**31 - 1), doc="seed of every random draw of this scenario")
    hall: HallSpec = param(doc="hall shell")
    crane: CraneSpec = param(doc="runway, bridge and trolley")
    stereo_camera: MountedCameraSpec = param(doc="the mapping camera under the trolley")
    sway_camera: MountedCameraSpec = param(doc="the rope camera on the trolley")
    markers: MarkerBoardSpec = param(doc="checkerboard markers")
    staff: StaffSpec = param(doc="levelling staff on the floor")
    rope: RopeSpec = param(doc="hoist rope, hook and payload")
    lighting: LightingSpec = param(doc="luminaires in photometric units, daylight, flicker")
    haze: HazeSpec = param(HazeSpec(), doc="dust haze (off by default)")
    objects: ObjectsSpec = param(ObjectsSpec(), doc="obstacles: boxes, cylinders, meshes, seeded goods")
    encoders: EncoderSpec = param(EncoderSpec(), doc="encoder model")
    stereo: StereoCaptureSpec = param(doc="stereo capture plan")
    sway_sequence: SwaySequenceSpec = param(SwaySequenceSpec(), doc="sway camera frame sequence")
    render: RenderSpec = param(RenderSpec(), doc="rendering")
    downlook: DownlookSpec = param(DownlookSpec(), doc="2-axis sway rig: down-looking camera, retro target, IR lamp (off)")


# ---------------------------------------------------------------------------------------------
# Loading: preset + file + dotted overrides, validated once.

def _read_toml(path: Path) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"file not found: {path}") from None
    except OSError as exc:
        raise ScenarioError(f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:  # a binary file given by mistake
        raise ScenarioError(f"{path} is not a UTF-8 text file (byte {exc.start} is {exc.object[exc.start]:#04x}); "
                            f"give a TOML file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"not valid TOML: {exc}", source=str(path)) from None


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def merge(base: dict, over: dict) -> dict:
    """Deep merge: tables merge key by key, everything else (arrays included) replaces."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def parse_override(text: str) -> tuple[list[str], object]:
    """``a.b.c=value`` with a TOML value (bare words are taken as strings)."""
    if "=" not in text:
        raise ScenarioError(f"override {text!r} is not KEY=VALUE (e.g. render.spp=16)")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ScenarioError(f"override {text!r} has an empty key path")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    data = copy.deepcopy(data)
    for text in overrides:
        keys, value = parse_override(text)
        node = data
        for k in keys[:-1]:
            nxt = node.get(k)
            if not isinstance(nxt, dict):
                nxt = node[k] = {}
            node = nxt
        node[keys[-1]] = value
    return data


def camera_model_names() -> list[str]:
    return sorted(p.stem for p in CAMERA_DIR.glob("*.toml"))


def _camera_fragment(which: str, model, source: str | None) -> dict:
    """A camera preset: ``camera`` (intrinsics, for the mount) and ``sensor`` (electronics)."""
    if not isinstance(model, str) or model not in camera_model_names():
        raise ScenarioError(f"{which}.model: unknown camera model {model!r}; known models: "
                            + ", ".join(camera_model_names()), source=source)
    return _read_toml(CAMERA_DIR / f"{model}.toml")


def _resolve_mesh_paths(layer: dict, base_dir: Path) -> dict:
    """Mesh paths of one layer (preset, file or overrides) made absolute, relative to its own folder."""
    meshes = layer.get("objects", {}).get("meshes") if isinstance(layer.get("objects"), dict) else None
    if not isinstance(meshes, list):
        return layer
    layer = copy.deepcopy(layer)
    for m in layer["objects"]["meshes"]:
        if isinstance(m, dict) and isinstance(m.get("path"), str) and not Path(m["path"]).is_absolute():
            m["path"] = str((base_dir / m["path"]).resolve())
    return layer


def layer_over(base: dict, layer: dict, *, base_dir: Path, source: str | None = None) -> dict:
    """``layer`` merged over ``base``: its mesh paths taken relative to ``base_dir``, and a camera
    ``model`` it names merged between the two (the model's keys beat the base's, the layer's own
    ``camera`` keys beat the model's)."""
    layer = _resolve_mesh_paths(layer, base_dir)
    out = copy.deepcopy(base)
    for which in MOUNTED_CAMERAS:
        cam = layer.get(which)
        if isinstance(cam, dict) and "model" in cam:
            frag = _camera_fragment(which, cam["model"], source)
            out = merge(out, {which: {"camera": frag.get("camera", {})},
                              which.replace("_camera", "_sensor"): frag.get("sensor", {})})
    return merge(out, layer)


def resolve_mapping(data: dict, *, source: str | None = None, base_dir: Path | None = None,
                    _resolving: tuple[str, ...] = ()) -> dict:
    """Merge a scenario mapping over its preset (``preset = "name"``)."""
    data = dict(data)
    name = data.pop("preset", None)
    base_dir = Path.cwd() if base_dir is None else base_dir
    if name is None:
        return layer_over({}, data, base_dir=base_dir, source=source)
    if not isinstance(name, str) or name not in preset_names():
        raise ScenarioError(f"preset: unknown preset {name!r}; known presets: {', '.join(preset_names())}",
                            source=source)
    if name in _resolving:
        raise ScenarioError(f"preset: presets {' -> '.join([*_resolving, name])} form a cycle", source=source)
    # A preset may itself name a preset it builds on (coil-store = industrial-bay + goods).
    base = resolve_mapping(_read_toml(PRESET_DIR / f"{name}.toml"), source=f"preset {name}",
                           base_dir=PRESET_DIR, _resolving=(*_resolving, name))
    return layer_over(base, data, base_dir=base_dir, source=source)


#: Sections of an experiment file that do not describe the hall (camera electronics, modules under
#: test, the closed-loop move): the scene-only loader skips them; ``harness.experiment.spec`` validates them.
NON_SCENE_SECTIONS = frozenset({"stereo_sensor", "sway_sensor", "modules", "loop"})


def merged_mapping(data: dict, *, source: str | None = None, overrides: list[str] = (),
                   base_dir: Path | None = None) -> dict:
    """The mapping merged over its preset, then the ``-s`` overrides (all sections, unvalidated).

    ``base_dir`` is where the mapping's relative mesh paths start (its file's folder; default: the
    working directory, which is also where overrides' paths start)."""
    merged = resolve_mapping(data, source=source, base_dir=base_dir)
    return layer_over(merged, apply_overrides({}, list(overrides)), base_dir=Path.cwd(), source=source)


def check_feasible(scn: Scenario, *, source: str | None = None) -> Scenario:
    """``scn`` if it is physically possible (:mod:`scenes.feasibility`), else every problem at once."""
    # Imported here: the checks need scenes.rig, which imports this module.
    from scenes.feasibility import feasibility_problems
    problems = feasibility_problems(scn)
    if problems:
        raise ScenarioError(problems, source=source)
    return scn


def scenario_from_mapping(data: dict, *, source: str | None = None, overrides: list[str] = (),
                          base_dir: Path | None = None) -> Scenario:
    """Validate a scenario mapping (merged over its preset, then the overrides), then check that the
    scene is physically possible; both report every problem at once, with key paths."""
    merged = merged_mapping(data, source=source, overrides=overrides, base_dir=base_dir)
    merged = {k: v for k, v in merged.items() if k not in NON_SCENE_SECTIONS}
    return check_feasible(build(Scenario, merged, source=source), source=source)


def load_scenario(path: str | Path, *, overrides: list[str] = ()) -> Scenario:
    """Read, merge over the preset, apply ``-s key=value`` overrides, validate. Writes nothing."""
    path = Path(path)
    return scenario_from_mapping(_read_toml(path), source=str(path), overrides=overrides,
                                 base_dir=path.resolve().parent)


def load_preset(name: str = "paper-lab", *, overrides: list[str] = ()) -> Scenario:
    return scenario_from_mapping({"preset": name}, source=f"preset {name}", overrides=overrides)
