"""The maps the SLAM keeps: the active one (tracked and extended by the mapper) and a few
earlier ones, kept only as relocalisation targets (ORB-SLAM3 calls this an atlas; there is no
map merging here). A map started after a long loss gets a new ``map_id`` -- its own frame and
scale -- and relocalising into an older map makes that one active again, under its old id."""

from __future__ import annotations

from dataclasses import dataclass, field

from monoexplore.slam.config import SlamConfig
from monoexplore.slam.map import SlamMap, TrackingView
from monoexplore.slam.mapper import MappingCore
from monoexplore.slam.pyramid import PinholeCamera


@dataclass
class MapSlot:
    map_id: int
    map: SlamMap
    core: MappingCore
    _view: TrackingView | None = field(default=None, repr=False)

    def view(self) -> TrackingView:
        """The map's tracking view, copied again only when the map has changed."""
        if self._view is None or self._view.version != self.map.version:
            self._view = self.map.tracking_view()
        return self._view


class Atlas:
    def __init__(self, camera: PinholeCamera, config: SlamConfig) -> None:
        self.cam = camera
        self.cfg = config
        self.slots: list[MapSlot] = []  # oldest first; the active one is ``active``
        self.active: MapSlot | None = None
        self._next_id = 0

    def new_map(self, keep_old: bool) -> MapSlot:
        """Start an empty map and make it active; keep up to ``max_maps - 1`` earlier ones
        with keyframes (``keep_old=False``: forget them all)."""
        if not keep_old:
            self.slots = []
        self.slots = [s for s in self.slots if s.map.keyframes][-(self.cfg.max_maps - 1):]
        smap = SlamMap()
        slot = MapSlot(self._next_id, smap, MappingCore(smap, self.cam, self.cfg))
        self._next_id += 1
        self.slots.append(slot)
        self.active = slot
        return slot

    def others(self) -> list[MapSlot]:
        """The inactive maps, most recent first."""
        return [s for s in reversed(self.slots) if s is not self.active]

    def activate(self, slot: MapSlot) -> None:
        self.slots.remove(slot)
        self.slots.append(slot)
        self.active = slot
