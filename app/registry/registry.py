"""The registry: robot sources → :class:`Robot`, content-derived ids, persistence.

Ids: a built-in robot's id is its catalog name; a URDF or DH robot's id is
``urdf-``/``dh-`` plus the first 16 hex digits of the SHA-256 of its canonical
source (text or table, name and tip frame), so every replica derives the same id.
Built Pinocchio models are cached by id; since an id fixes its content, a
cached model is never stale.
"""

from __future__ import annotations

import hashlib
import json
import logging
import threading
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ..errors import KinserveError, NotFound, TooLarge, unknown
from ..kinematics.robot import Robot
from .catalog import CatalogEntry, catalog
from .dh import build_dh_robot
from .sources import RECORD, BuiltinRecord, DHRecord, DHTable, RobotRecord
from .store import RobotStore
from .urdf import UrdfLimits, build_urdf_robot

log = logging.getLogger("kinserve.registry")


def _parsed(robot_id: str, raw: dict[str, Any] | None) -> RobotRecord | None:
    """A stored record as its typed source, or None (logged) when it does not fit the record schema."""
    if raw is None:
        return None
    try:
        return RECORD.validate_python(raw)
    except ValidationError as exc:
        log.warning("skipping malformed robot record %s: %s", robot_id, exc.errors(include_url=False)[:3])
        return None


class StoreFull(KinserveError):
    status_code = 409


def content_id(kind: str, content: Any, name: str | None, tip_frame: str | None) -> str:
    canonical = json.dumps({"kind": kind, "content": content, "name": name, "tip_frame": tip_frame}, sort_keys=True)
    return f"{kind}-{hashlib.sha256(canonical.encode('utf-8')).hexdigest()[:16]}"


class Registry:
    """Loads, stores and finds robots; safe to share between threads."""

    def __init__(self, data_dir: Path, urdf_limits: UrdfLimits = UrdfLimits(), max_robots: int = 1000) -> None:
        self.store = RobotStore(data_dir)
        self.urdf_limits = urdf_limits
        self.max_robots = max_robots
        self._cache: dict[str, Robot] = {}
        self._lock = threading.Lock()

    # -- building -------------------------------------------------------------
    def _build(self, record: RobotRecord) -> Robot:
        if isinstance(record, BuiltinRecord):
            return self.builtin(record.content)
        if isinstance(record, DHRecord):
            return build_dh_robot(record.content)
        return build_urdf_robot(record.content, name=record.name, tip_frame=record.tip_frame, limits=self.urdf_limits)

    def _cached(self, robot_id: str, build: Any) -> Robot:
        robot = self._cache.get(robot_id)
        if robot is None:
            robot = build()
            with self._lock:
                robot = self._cache.setdefault(robot_id, robot)
        return robot

    def builtin(self, name: str) -> Robot:
        """The built-in robot ``name`` (404 with close matches if there is none)."""
        entry = catalog().get(name)
        if entry is None:
            raise unknown("built-in robot", name, catalog())
        return self._cached(name, lambda: self._build_entry(entry))

    @staticmethod
    def _build_entry(entry: CatalogEntry) -> Robot:
        if entry.source == "dh":
            return build_dh_robot(DHTable.model_validate_json(entry.path.read_bytes()))
        return build_urdf_robot(
            entry.path.read_bytes(),
            name=entry.name,
            tip_frame=entry.tip_frame,
            limits=UrdfLimits(max_bytes=10_000_000, max_links=10_000, max_joints=10_000),
        )

    # -- queries --------------------------------------------------------------
    def cached(self, robot_id: str) -> Robot | None:
        """The robot if its model is built already and it is still stored (or a built-in); else None. Cheap."""
        robot = self._cache.get(robot_id)
        if robot is None:
            return None
        if robot_id in catalog() or self.store.exists(robot_id):
            return robot
        return None

    def get(self, robot_id: str) -> Robot:
        """A stored robot by id, or a built-in by catalog name."""
        if self.store.exists(robot_id):
            raw = self.store.read(robot_id)
            record = _parsed(robot_id, raw)
            if record is not None:
                return self._cached(robot_id, lambda: self._build(record))
        if robot_id in catalog():
            return self.builtin(robot_id)
        raise unknown("robot", robot_id, [*self.store.ids(), *catalog()])

    def loaded(self) -> list[tuple[str, Robot]]:
        """Every stored robot that still builds, oldest first."""
        out = []
        for robot_id in self.store.ids():
            try:
                out.append((robot_id, self.get(robot_id)))
            except KinserveError:
                continue
        return out

    # -- changes --------------------------------------------------------------
    def _add(self, record: dict[str, Any], robot: Robot) -> bool:
        """Persist ``record`` unless already stored; True when it is new."""
        robot_id = record["id"]
        if self.store.exists(robot_id):
            return False
        if self.store.count() >= self.max_robots:
            raise StoreFull(f"the store holds {self.max_robots} robots, the limit (KINSERVE_MAX_ROBOTS); delete one first")
        with self._lock:
            self._cache.setdefault(robot_id, robot)
        return self.store.write(record)

    def load_builtin(self, name: str) -> tuple[str, Robot, bool]:
        robot = self.builtin(name)
        return name, robot, self._add({"id": name, "kind": "builtin", "content": name}, robot)

    def load_urdf(self, text: str, name: str | None = None, tip_frame: str | None = None) -> tuple[str, Robot, bool]:
        robot = build_urdf_robot(text, name=name, tip_frame=tip_frame, limits=self.urdf_limits)
        robot_id = content_id("urdf", text, name, tip_frame)
        record = {"id": robot_id, "kind": "urdf", "content": text, "name": name, "tip_frame": tip_frame}
        return robot_id, robot, self._add(record, robot)

    def load_dh(self, table: DHTable) -> tuple[str, Robot, bool]:
        if len(table.links) > self.urdf_limits.max_dof:
            raise TooLarge(
                f"dh.links has {len(table.links)} links; the limit (KINSERVE_MAX_DOF) is {self.urdf_limits.max_dof}, "
                "because Pinocchio's working memory grows like n³"
            )
        content = table.model_dump(mode="json", exclude_none=True)
        robot = build_dh_robot(table)
        robot_id = content_id("dh", content, None, None)
        return robot_id, robot, self._add({"id": robot_id, "kind": "dh", "content": content}, robot)

    def delete(self, robot_id: str) -> None:
        if not self.store.delete(robot_id):
            if robot_id in catalog():
                raise NotFound(f"built-in robot {robot_id!r} is not loaded, so there is nothing to delete")
            raise unknown("robot", robot_id, self.store.ids())
