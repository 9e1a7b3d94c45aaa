"""Goods on the floor of a store, placed from the scenario's seed: steel coils, pallets, racks, containers.

Scenario section ``[objects.procedural]``; :func:`scenes.placement.procedural_objects` places them.
Default sizes are the standard articles (say where each comes from); counts default to 0.
"""
from __future__ import annotations

from dataclasses import dataclass

from scenes.spec import param

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


def _check_range(name: str, lo_hi) -> None:
    if lo_hi[0] > lo_hi[1]:
        raise ValueError(f"{name} = {list(lo_hi)} must be [lo, hi] with lo <= hi")


@dataclass(frozen=True, kw_only=True)
class CoilGoodsSpec:
    """Hot-rolled steel coils lying on their side (eye horizontal), axis along x or y at random.

    Default sizes: hot-rolled strip coils of 10-30 t have outer diameters of about 1.0-2.1 m and
    strip widths of 0.6-2.0 m (steel producers' coil data sheets; ranges are indicative).
    """

    count: int = param(0, range=(0, 2000))
    diameter_m: Vec2 = param((1.0, 2.0), unit="m", gt=0.0, doc="outer diameter, drawn uniformly in [lo, hi]")
    width_m: Vec2 = param((0.8, 1.8), unit="m", gt=0.0, doc="strip width (the cylinder's length)")
    albedo: Vec3 = param((0.18, 0.18, 0.2), unit="1", range=(0.0, 1.0), doc="mill-scale steel, dark grey")

    def __post_init__(self):
        _check_range("diameter_m", self.diameter_m)
        _check_range("width_m", self.width_m)


@dataclass(frozen=True, kw_only=True)
class PalletGoodsSpec:
    """Pallets with a stack of cartons on each.

    Default pallet: the EUR pallet of EN 13698-1, 1.2 x 0.8 x 0.144 m. Carton heights and stack
    heights are assumptions (typical boxed goods).
    """

    count: int = param(0, range=(0, 2000))
    pallet_m: Vec3 = param((1.2, 0.8, 0.144), unit="m", gt=0.0, doc="pallet size along x, y, z")
    layers: tuple[int, int] = param((1, 3), range=(0, 20), doc="cartons stacked on a pallet, drawn in [lo, hi]")
    box_height_m: Vec2 = param((0.3, 0.6), unit="m", gt=0.0, doc="height of each carton")
    box_inset_m: float = param(0.03, unit="m", range=(0.0, 0.3), doc="cartons are this much smaller than the pallet per side")
    pallet_albedo: Vec3 = param((0.55, 0.42, 0.28), unit="1", range=(0.0, 1.0), doc="pine wood")
    box_albedo: Vec3 = param((0.6, 0.48, 0.33), unit="1", range=(0.0, 1.0), doc="corrugated board")

    def __post_init__(self):
        _check_range("layers", self.layers)
        _check_range("box_height_m", self.box_height_m)
        if 2 * self.box_inset_m >= min(self.pallet_m[:2]):
            raise ValueError(f"box_inset_m = {self.box_inset_m} leaves no carton on a {self.pallet_m[:2]} pallet")


@dataclass(frozen=True, kw_only=True)
class RackGoodsSpec:
    """Pallet racks: four uprights and ``levels`` shelf decks.

    Default bay: 2.7 m beam length x 1.1 m frame depth (a common selective pallet-rack bay for two
    EUR pallets), 4.5 m high; upright and deck sizes are assumptions.
    """

    count: int = param(0, range=(0, 500))
    size_m: Vec3 = param((2.7, 1.1, 4.5), unit="m", gt=0.0, doc="length, depth, height of one bay")
    levels: int = param(3, range=(1, 20), doc="shelf decks, evenly spaced from the floor to the top")
    upright_m: float = param(0.1, unit="m", gt=0.0, doc="upright section (square)")
    deck_m: float = param(0.1, unit="m", gt=0.0, doc="deck thickness")
    albedo: Vec3 = param((0.1, 0.25, 0.55), unit="1", range=(0.0, 1.0), doc="blue-painted steel")

    def __post_init__(self):
        if 2 * self.upright_m >= min(self.size_m[:2]):
            raise ValueError(f"upright_m = {self.upright_m} does not fit a {self.size_m[:2]} bay")
        if self.levels * self.deck_m >= self.size_m[2]:
            raise ValueError(f"{self.levels} decks of {self.deck_m} m do not fit a {self.size_m[2]} m high rack")


@dataclass(frozen=True, kw_only=True)
class ContainerGoodsSpec:
    """Closed freight containers. Default: ISO 668 series 1C (20 ft), 6.058 x 2.438 x 2.591 m."""

    count: int = param(0, range=(0, 200))
    size_m: Vec3 = param((6.058, 2.438, 2.591), unit="m", gt=0.0)
    albedo: Vec3 = param((0.5, 0.12, 0.08), unit="1", range=(0.0, 1.0), doc="red-painted steel")


@dataclass(frozen=True, kw_only=True)
class ProceduralGoodsSpec:
    """Where and how densely the seeded goods go.

    Each item is placed at a uniform random position (and a yaw of 0 or 90 deg) inside ``region_m``;
    a draw is rejected when its footprint comes closer than ``clearance_m`` to another item, closer
    than ``keep_clear_m`` to a marker, the staff or the payload, or when it would block the stereo
    camera's view of a marker board or the staff, or a lamp's light on the lux meter's point.
    Containers are placed first, then racks, coils and pallets (largest first).
    """

    region_m: tuple[float, float, float, float] = param(unit="m", doc="floor area (x0, y0, x1, y1) the goods occupy")
    clearance_m: float = param(0.3, unit="m", range=(0.0, 10.0), doc="free floor between two items' footprints")
    keep_clear_m: float = param(0.5, unit="m", range=(0.0, 10.0),
                                doc="free floor around marker pedestals, the staff and the payload")
    max_tries: int = param(500, range=(1, 100000), doc="draws per item before placement gives up")
    containers: ContainerGoodsSpec = param(ContainerGoodsSpec())
    racks: RackGoodsSpec = param(RackGoodsSpec())
    coils: CoilGoodsSpec = param(CoilGoodsSpec())
    pallets: PalletGoodsSpec = param(PalletGoodsSpec())

    def __post_init__(self):
        x0, y0, x1, y1 = self.region_m
        if not (x0 < x1 and y0 < y1):
            raise ValueError(f"region_m = {list(self.region_m)} must be (x0, y0, x1, y1) with x0 < x1 and y0 < y1")
