"""The registry: robot sources → :class:`Robot`, content-derived ids, persistence.

Ids: a built-in robot's id is its catalog name; a URDF or DH robot's id is
``urdf-``/``dh-`` plus the first 16 hex digits of the SHA-256 of its canonical
source (text or table, name and tip frame), so every replica derives the same id.
Built robots are kept in an LRU cache bounded in bytes (``KINSERVE_MODEL_CACHE_BYTES``,
sized by :func:`model_bytes`); since an id fixes its content, a cached model is
never stale, and an evicted one is rebuilt from its record on demand. Records
live in a :class:`Store` (a data directory or an object store shared by
replicas); each replica's cache is read-through: a miss reads the record and
builds it, and a hit is used while the store still holds the record
(:meth:`Store.known`: a stat, or within ``KINSERVE_STORE_TTL`` of the last time
the object store was asked), so a delete elsewhere answers 404 here too.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Iterator, Mapping
from functools import partial
from pathlib import Path
from typing import Any

import pinocchio as pin

from ..errors import KinserveError, NotFound, StorageError, StoreFull, StoreUnavailable, TooLarge, unknown
from ..kinematics import core
from ..kinematics.collision import CollisionModel, collision_model
from ..kinematics.ik import table_bytes
from ..kinematics.robot import DATA_POOL_SIZE, MODEL_POOL_SIZE, Robot, data_bytes, model_copy_bytes
from ..metrics import HITS, MISSES, cache_changed
from .archive import ArchiveLimits
from .cache import ByteLRU
from .catalog import CatalogEntry, catalog
from .dh import build_dh_robot
from .erd_manifest import BUILTIN_LIMITS, srdf_path
from .meshcache import MeshCache
from .package import MAX_URI_CHARS, PackageFiles, mesh_uris, read_package
from .records import DEFAULT_MAX_RECORD_BYTES, Store
from .sources import RECORD, BuiltinRecord, DHRecord, DHTable, RobotRecord
from .srdf import MAX_GROUPS, MAX_STATES, disabled_pairs
from .store import RobotStore
from .summary import describe, stored, with_summary
from .urdf import UrdfLimits, build_urdf_robot
from .visual import builtin_mesh
from .xmlread import read_xml

__all__ = ["Registry", "StoreFull", "content_id", "model_bytes", "record_bytes", "DATA_COPIES", "DEFAULT_MODEL_CACHE_BYTES"]

log = logging.getLogger("kinserve.store")
# pin.Data kept per robot: its pool (shared with its compiled core: Robot.cede_idle_data), one per idle pin.ModelPool
DATA_COPIES = DATA_POOL_SIZE + MODEL_POOL_SIZE
DEFAULT_MODEL_CACHE_BYTES = 512 << 20
SUMMARY_CACHE_BYTES = 64 << 20  # listed robots' summaries (a few kB each; ~1.7 MB at 1000 links of 250-character names)
Compute = Callable[[Callable[[], Robot]], Robot]  # runs a model build (the API: in its compute pool, a few at a time)


def inline(build: Callable[[], Robot]) -> Robot:
    """A build run where it is asked for (scripts, tests, listings)."""
    return build()


def with_collisions(build: Callable[[], Robot]) -> Callable[[], Robot]:
    """``build`` followed by the robot's collision model (reading its meshes) and its compiled core (when batches
    use it: up to 0.2 s for 1000 joints), so all are built where the build runs (the compute pool, not the event
    loop of a small first request) and the cache counts them."""

    def run() -> Robot:
        robot = build()
        collision_model(robot)
        core.prepare(robot)
        return robot

    return run


def model_bytes(model: pin.Model, data_copies: int = DATA_COPIES) -> int:
    """Estimated resident bytes of a built robot: its ``pin.Model``, the Python side, ``data_copies`` ``pin.Data``.

    Fitted to VmRSS growth over 20 copies of n-joint revolute chains (pin 4.1.0,
    x86-64): a Model is ≈ 1.8 KB·n + 18 B·n² (joint ``supports``) + 240 B per frame
    (n = 6: 10 KiB, 100: 0.30 MiB, 300: 2.0 MiB); a Data is ≈ 32 B·nv³ (its
    nv×nv×nv derivative tensors) + 400 B·nv² + 16 KiB per joint + 128 B per frame
    (measured n = 6: 108 KiB, 50: 5.2 MiB, 100: 36 MiB, 200: 257 MiB, 300: 852 MiB;
    the fit is within −2 %…+20 % of those). With mimic joints part of a Data is
    sized by ``nvExtended`` (the joints, mimic ones included): + 16 B·(nvE² − nv²) +
    96 B·nv·(nvE − nv) (measured 64 DoF and 999 joints: 45 MiB; 20 and 999: 30 MiB;
    64 and 500: 23 MiB; within −13 %…+5 %). Plus 64 KiB and ~600 B per frame and
    joint for the :class:`Robot`'s Python objects; and the compiled core's own copy of the Model
    (:mod:`app.kinematics.core`; its idle Data are taken from the robot's pool, so ``data_copies`` counts them).
    """
    model_part = 65_536 + 2 * model_copy_bytes(model) + 600 * (model.nframes + model.njoints)  # 2: the core's copy
    return model_part + data_copies * data_bytes(model)


def content_id(kind: str, content: Any, name: str | None, tip_frame: str | None, **more: Any) -> str:
    """The id of a source: a hash of everything it is built from (``more``: further fields, which count only when
    given, so the ids of sources without them stay what they were)."""
    given = {k: v for k, v in more.items() if v}
    canonical = json.dumps({"kind": kind, "content": content, "name": name, "tip_frame": tip_frame, **given}, sort_keys=True)
    return f"{kind}-{hashlib.sha256(canonical.encode('utf-8')).hexdigest()[:16]}"


def record_bytes(urdf_limits: UrdfLimits, max_meshes: int = ArchiveLimits.max_files) -> int:
    """The largest stored record to read (and to write: :func:`app.registry.store.record_payload`). Its URDF and
    SRDF are at most 6× longer once JSON-escaped (a control character becomes six), and its summary holds each
    frame's name about three times (``frames``, ``frame_parents``' keys and values), each moving joint's, each
    mimic or locked joint's with its leader, each SRDF group's and named pose's joints, at most 12 bytes a
    character (an escaped surrogate pair); a package's record also maps up to ``max_meshes`` mesh URIs to their
    digests: 75 MB at the default limits."""
    name = 12 * urdf_limits.max_name_chars + 8
    frames = urdf_limits.max_links + urdf_limits.max_joints + 2  # links, joints, the universe and a DH tool
    dofs = urdf_limits.max_dof * (3 * name + 600)  # joints, with limits and axis, and a warning each
    mimic_or_locked = urdf_limits.max_joints * (2 * name + 80)
    semantic = (MAX_GROUPS + MAX_STATES) * (name + urdf_limits.max_dof * (name + 30))
    summary = 3 * frames * name + dofs + mimic_or_locked + semantic + (64 << 10)
    meshes = max_meshes * (12 * MAX_URI_CHARS + 72)  # "uri": "<64 hex digits>",
    return 2 * 6 * urdf_limits.max_bytes + summary + meshes + (1 << 20)


def source_of(record: Mapping[str, Any]) -> dict[str, Any]:
    """A stored record without the summary stored beside it: what the robot is built from."""
    return {k: v for k, v in record.items() if k != "summary"}


class Registry:
    """Loads, stores and finds robots; safe to share between threads."""

    def __init__(
        self,
        data_dir: Path,
        urdf_limits: UrdfLimits = UrdfLimits(),
        max_robots: int = 1000,
        model_cache_bytes: int = DEFAULT_MODEL_CACHE_BYTES,
        store: Store | None = None,
        archive_limits: ArchiveLimits = ArchiveLimits(),
        mesh_cache: MeshCache | None = None,
    ) -> None:
        """``store`` defaults to the filesystem store in ``data_dir``; ``mesh_cache`` (the local copies of
        packages' files) to ``<data_dir>/mesh-cache``."""
        self.store: Store = store if store is not None else RobotStore(data_dir, max_record_bytes=record_bytes(urdf_limits, archive_limits.max_files))
        self.archive_limits = archive_limits
        self.meshes = mesh_cache if mesh_cache is not None else MeshCache(Path(data_dir) / "mesh-cache")
        self.urdf_limits = urdf_limits
        self.max_robots = max_robots
        self.model_cache_bytes = model_cache_bytes
        self._cache: ByteLRU[Robot] = ByteLRU(model_cache_bytes, self.robot_bytes, on_change=cache_changed)
        self._summaries: ByteLRU[dict[str, Any]] = ByteLRU(SUMMARY_CACHE_BYTES, lambda d: len(json.dumps(d)))

    # -- building -------------------------------------------------------------
    def _build(self, record: RobotRecord, meshes: Mapping[str, Path] | None = None) -> Robot:
        """The robot of a record; a package's collision meshes are the files ``meshes`` holds (:meth:`_fetch_meshes`)."""
        if isinstance(record, BuiltinRecord):
            return self.builtin(record.content)
        if isinstance(record, DHRecord):
            return build_dh_robot(record.content, self.urdf_limits.max_collision_pairs)
        robot = build_urdf_robot(
            record.content,
            name=record.name,
            tip_frame=record.tip_frame,
            limits=self.urdf_limits,
            locked_joints=record.locked_joints,
            srdf=record.srdf,
            group=record.group,
            meshes=None if record.meshes is None else (meshes or {}).get,
        )
        if record.meshes is not None:
            robot.package = PackageFiles.of(record.content, record.meshes)
        return robot

    def _fetch_meshes(self, record: Mapping[str, Any]) -> dict[str, Path]:
        """The local files of a stored package's collision meshes, fetched from the store into the mesh cache
        where they are not there yet (here, not in the compute pool: the store's calls wait on I/O). A mesh the
        store lacks is left out (the robot then says it has no collision model, and why)."""
        meshes = record.get("meshes")
        if record.get("kind") != "urdf" or not isinstance(meshes, dict) or not isinstance(record.get("content"), str):
            return {}
        try:
            _, collision = mesh_uris(read_xml(record["content"]))
        except KinserveError:
            return {}  # the build says why
        out: dict[str, Path] = {}
        for uri in collision:
            digest = meshes.get(uri)
            if isinstance(digest, str):
                path = self.mesh_file(record["id"], uri, digest)
                if path is not None:
                    out[uri] = path
        return out

    def mesh_file(self, robot_id: str, uri: str, digest: str) -> Path | None:
        """The local copy of a package robot's mesh ``uri`` (stored as ``digest``), fetched from the store into
        the mesh cache if needed; None when the store does not hold it."""
        limit = self.archive_limits.max_unpacked_bytes
        return self.meshes.fetch(digest, Path(uri).suffix, lambda: self.store.get_blob(robot_id, digest, limit))

    def robot_bytes(self, robot: Robot) -> int:
        """What ``robot`` may hold in the cache: :func:`model_bytes`, the IK seed tables it may build and its
        collision model (its meshes' BVHs and the pairs' data); 413 if
        the model alone is over ``KINSERVE_MODEL_CACHE_BYTES``."""
        nbytes = model_bytes(robot.model)
        if nbytes > self.model_cache_bytes:
            raise TooLarge(
                f"robot {robot.name!r} ({robot.dof} joints) needs about {nbytes / 2**20:.1f} MiB of model memory "
                f"({DATA_COPIES} pin.Data), over the model cache of {self.model_cache_bytes / 2**20:.1f} MiB "
                "(KINSERVE_MODEL_CACHE_BYTES)"
            )
        built = robot.collision_cache
        package = len(robot.package.urdf) if isinstance(robot.package, PackageFiles) else 0  # the URDF a package serves
        return nbytes + table_bytes(robot.dof) + (built.nbytes if isinstance(built, CollisionModel) else 0) + package

    def _cached(self, robot_id: str, build: Callable[[], Robot], compute: Compute = inline) -> Robot:
        robot = self._cache.get(robot_id)
        if robot is not None:
            HITS.inc()
            return robot

        def counted() -> Robot:
            MISSES.inc()
            return compute(with_collisions(build))

        return self._cache.get_or_build(robot_id, counted)

    def _build_stored(self, record: Mapping[str, Any], meshes: Mapping[str, Path] | None = None) -> Robot:
        """Build a stored record; any failure means the record is unusable (:class:`BrokenRecord`, then skipped)."""
        try:
            return self._build(RECORD.validate_python(source_of(record)), meshes)  # the same DH model as a body or a built-in file
        except (StoreUnavailable, StorageError):
            raise  # the store or the disk, for now: the record may build next time
        except Exception as exc:  # stored data is untrusted: whatever it raises, it does not build
            reason = exc.message if isinstance(exc, KinserveError) else f"{type(exc).__name__}: {str(exc)[:300]}"
            raise self.store.reject(record["id"], f"it does not build: {reason}") from None

    def builtin(self, name: str, compute: Compute = inline) -> Robot:
        """The built-in robot ``name`` (404 with close matches if there is none); built by ``compute``."""
        entry = catalog().get(name)
        if entry is None:
            raise unknown("built-in robot", name, catalog())
        return self._cached(name, lambda: self.build_entry(entry), compute)

    @staticmethod
    def build_entry(entry: CatalogEntry) -> Robot:
        """The robot of a catalog entry, built from its file."""
        if entry.source == "dh":
            return build_dh_robot(DHTable.model_validate_json(entry.path.read_bytes()))
        shipped = srdf_path(entry.path)
        srdf = shipped if entry.group is not None else None
        return build_urdf_robot(
            entry.path.read_bytes(),
            name=entry.name,
            tip_frame=entry.tip_frame,
            limits=BUILTIN_LIMITS,
            srdf=None if srdf is None else srdf.read_bytes(),
            group=entry.group,
            meshes=builtin_mesh if entry.curated else None,  # only the curated arms' meshes are in the image
            disabled_pairs=None if shipped is None else disabled_pairs(shipped.read_bytes()),
        )

    # -- queries --------------------------------------------------------------
    def cached(self, robot_id: str) -> Robot | None:
        """The robot if its model is built already and it is still stored (or a built-in); else None. Cheap."""
        robot = self._cache.get(robot_id)
        if robot is None:
            return None
        stored = robot_id in catalog() or self.store.known(robot_id)
        if stored:
            HITS.inc()
            return robot
        if stored is False:
            self._cache.discard(robot_id)  # deleted by another process
        return None  # None: only the object store can tell; get() asks it

    def get(self, robot_id: str, compute: Compute = inline) -> Robot:
        """A stored robot by id, or a built-in by catalog name (404 naming the reason for an unusable record); a
        model not cached is built by ``compute`` (the store's calls are not: they wait on I/O, not on a CPU)."""
        if robot_id in catalog():
            return self.builtin(robot_id, compute)  # a stored built-in's record only names it
        robot = self._cache.get(robot_id)
        if robot is not None:
            if self.store.exists(robot_id):  # in an object store, a HEAD once per KINSERVE_STORE_TTL
                HITS.inc()
                return robot
            self._cache.discard(robot_id)  # deleted through another process or replica
        record = self.store.read(robot_id)
        if record is not None:
            meshes = self._fetch_meshes(record)
            return self._cached(robot_id, lambda: self._build_stored(record, meshes), compute)
        raise unknown("robot", robot_id, [*self._seen_ids(), *catalog()])

    def _seen_ids(self) -> list[str]:
        """Stored robots this process has used lately (for a 404's close matches): no store call, so a stream of
        unknown ids costs the object store nothing."""
        builtins = catalog()
        return [i for i in dict.fromkeys([*self._summaries.keys(), *self._cache.keys()]) if i not in builtins]

    def summary(self, robot_id: str, robot: Robot) -> dict[str, Any]:
        """The summary of ``robot`` stored as ``robot_id`` (:func:`describe`), kept for the listing."""
        return self._summaries.get_or_build(robot_id, lambda: describe(robot_id, robot))

    def _listed(self, robot_id: str) -> dict[str, Any]:
        """A stored robot's summary for the listing: described from its model when that is built, else read from
        its record (stored there at load); a record without one (stored by an older version) is built here."""
        robot = self.cached(robot_id)
        if robot is not None:
            return describe(robot_id, robot)
        record = self.store.read(robot_id)
        if record is None:
            raise NotFound(f"robot {robot_id!r} was deleted meanwhile")
        kept = stored(record)
        if kept is None:
            meshes = self._fetch_meshes(record)
            return describe(robot_id, self._cached(robot_id, lambda: self._build_stored(record, meshes)))
        try:  # the source's shape, without a build: a record that would not validate is not listed
            RECORD.validate_python(source_of(record))
        except ValueError as exc:
            raise self.store.reject(robot_id, f"it does not build: {str(exc)[:300]}") from None
        return kept

    def summaries(self, after: str | None = None) -> Iterator[tuple[dict[str, Any], bool]]:
        """The summary of each stored robot whose id sorts after ``after`` (all if None), in id order, and whether
        more ids follow it; 503 if the store cannot be listed. Unusable records, robots over the model budget and
        robots deleted meanwhile are skipped. Summaries are kept apart from the models (``SUMMARY_CACHE_BYTES``),
        so listing again rebuilds nothing the model cache has evicted."""
        ids = sorted(i for i in self.store.ids() if after is None or i > after)
        for k, robot_id in enumerate(ids):
            try:
                value = self._summaries.get_or_build(robot_id, partial(self._listed, robot_id))
            except (NotFound, TooLarge):  # unusable (logged where found), over the model budget, or deleted meanwhile
                continue
            yield value, k + 1 < len(ids)

    def cache_info(self) -> dict[str, int]:
        """Entries and estimated bytes of the model cache, and its budget."""
        return {"entries": len(self._cache), "bytes": self._cache.total_bytes, "max_bytes": self.model_cache_bytes}

    # -- changes --------------------------------------------------------------
    def _add(self, record: dict[str, Any], robot: Robot) -> bool:
        """Persist ``record`` unless already stored; True when it is new."""
        robot_id = record["id"]
        self.robot_bytes(robot)  # 413 before anything is stored
        record = with_summary(record, robot)  # so a listing after a restart need not build it
        # fresh: a record this process saw may have been deleted through another replica since (then store it again)
        created = not self.store.exists(robot_id, fresh=True) and self.store.write(record, max_records=self.max_robots)
        self._cache.put(robot_id, robot)
        self._summaries.put(robot_id, record["summary"]["robot"])
        return created

    def load_builtin(self, name: str, compute: Compute = inline) -> tuple[str, Robot, bool]:
        robot = self.builtin(name, compute)
        return name, robot, self._add({"id": name, "kind": "builtin", "content": name}, robot)

    def load_urdf(
        self,
        text: str,
        name: str | None = None,
        tip_frame: str | None = None,
        compute: Compute = inline,
        locked_joints: Mapping[str, float] | None = None,
        srdf: str | None = None,
        group: str | None = None,
    ) -> tuple[str, Robot, bool]:
        """Load a URDF (with its locks and SRDF: :func:`build_urdf_robot`); (id, robot, whether it is new)."""
        more: dict[str, Any] = {"locked_joints": dict(sorted((locked_joints or {}).items())), "srdf": srdf, "group": group}
        robot = compute(with_collisions(lambda: build_urdf_robot(text, name=name, tip_frame=tip_frame, limits=self.urdf_limits, **more)))
        tip_frame = None if tip_frame == robot.default_tip else tip_frame  # equal meaning, equal id
        robot_id = content_id("urdf", text, name, tip_frame, **more)
        record: dict[str, Any] = {"id": robot_id, "kind": "urdf", "content": text, "name": name, "tip_frame": tip_frame}
        record.update({k: v for k, v in more.items() if v})
        return robot_id, robot, self._add(record, robot)

    def load_package(
        self,
        data: bytes,
        urdf: str | None = None,
        srdf: str | None = None,
        name: str | None = None,
        tip_frame: str | None = None,
        compute: Compute = inline,
        locked_joints: Mapping[str, float] | None = None,
        group: str | None = None,
    ) -> tuple[str, Robot, bool]:
        """Load a robot package (:func:`app.registry.package.read_package`: an archive's URDF, its meshes, its
        SRDF); (id, robot, whether it is new). The id also covers every mesh's bytes (their SHA-256 by URI), not
        the archive's format or layout. The meshes are stored as blobs beside the record, before it; a failed
        load leaves nothing behind (the blobs of a record that was not stored are removed again)."""
        package = read_package(data, urdf, srdf, self.archive_limits)
        paths = {uri: self.meshes.put(digest, Path(uri).suffix, package.files[uri]) for uri, digest in package.digests.items()}
        more: dict[str, Any] = {
            "locked_joints": dict(sorted((locked_joints or {}).items())),
            "srdf": package.srdf,
            "group": group,
        }
        robot = compute(
            with_collisions(
                lambda: build_urdf_robot(package.urdf, name=name, tip_frame=tip_frame, limits=self.urdf_limits, meshes=paths.get, **more)
            )
        )
        robot.package = PackageFiles.of(package.urdf, package.digests)
        tip_frame = None if tip_frame == robot.default_tip else tip_frame  # equal meaning, equal id
        digests = dict(sorted(package.digests.items()))
        robot_id = content_id("urdf", package.urdf, name, tip_frame, **more, meshes=digests)
        record: dict[str, Any] = {"id": robot_id, "kind": "urdf", "content": package.urdf, "name": name, "tip_frame": tip_frame}
        record.update({k: v for k, v in more.items() if v})
        record["meshes"] = digests
        self.robot_bytes(robot)  # 413 before anything is stored
        try:
            for digest, uri in {d: u for u, d in digests.items()}.items():  # each distinct file once
                self.store.put_blob(robot_id, digest, package.files[uri])
            return robot_id, robot, self._add(record, robot)
        except KinserveError:
            if not self.store.exists(robot_id, fresh=True):
                self.store.delete_blobs(robot_id)
            raise

    def load_dh(self, table: DHTable, compute: Compute = inline) -> tuple[str, Robot, bool]:
        if len(table.links) > self.urdf_limits.max_dof:
            raise TooLarge(
                f"dh.links has {len(table.links)} links; the limit (KINSERVE_MAX_DOF) is {self.urdf_limits.max_dof}, "
                "because Pinocchio's working memory grows like n³"
            )
        content = table.model_dump(mode="json", exclude_none=True)
        robot = compute(with_collisions(lambda: build_dh_robot(table, self.urdf_limits.max_collision_pairs)))
        robot_id = content_id("dh", content, None, None)
        return robot_id, robot, self._add({"id": robot_id, "kind": "dh", "content": content}, robot)

    def delete(self, robot_id: str) -> None:
        """Remove a stored robot (its record even if unusable) and forget its model (a built-in stays cached)."""
        removed = self.store.delete(robot_id)
        if removed and robot_id.startswith("urdf-"):
            try:
                self.store.delete_blobs(robot_id)  # a package's meshes: nothing else refers to them
            except KinserveError as exc:
                log.warning("robot %s was deleted, but not all of its mesh files: %s", robot_id, exc.message)
        if robot_id not in catalog():
            self._cache.discard(robot_id)
        self._summaries.discard(robot_id)
        if not removed:
            if robot_id in catalog():
                raise NotFound(f"built-in robot {robot_id!r} is not loaded, so there is nothing to delete")
            raise unknown("robot", robot_id, self.store.ids())


def open_store(settings: Any, max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES) -> Store:
    """The store ``KINSERVE_STORE`` names: ``dir`` (``KINSERVE_DATA_DIR``) or ``s3://bucket[/prefix]``."""
    if settings.store == "dir":
        return RobotStore(settings.data_dir, max_record_bytes=max_record_bytes)
    from .s3store import S3Store  # boto3 is imported only when an object store is configured

    return S3Store.from_settings(settings, max_record_bytes=max_record_bytes)
