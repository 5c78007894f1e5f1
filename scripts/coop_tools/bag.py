"""Bags of a run: write a :class:`RunSeries` as a rosbag2 bag, read any run bag back.

:func:`write_bag` writes every topic of ``run_topics(platforms)`` (DESIGN.md "Topics") plus
``/run_info``, step by step, with the message definitions and reliable QoS profiles embedded, so
that ``ros2 bag play`` on a full ROS install (with ``coop_stewart_msgs`` built) replays it.
:func:`read_bag` reads a bag of either storage plugin, written by :func:`write_bag` or recorded
from the multi-process system, back into a :class:`RunSeries`. Messages are matched by their
step index (the ``step`` field, or the header stamp divided by ``dt``), never by the bag's record
timestamps, which a ROS recorder sets to receive times.

What the bag carries and :func:`read_bag` reconstructs, per step k (``t_k = k dt``):

- ``/object/state`` (ObjectState, step k): ``p_W``, ``q_WO``, ``v_W``, ``w_W``; its ``accel`` is
  the acceleration of step k-1, so ``acc_W[k]`` comes from the state of step k+1. The last step's
  acceleration is in no topic and reads back as NaN unless the bag holds state k+1.
- ``/object/pose_desired`` (PoseStamped): ``p_d_W``, ``q_d_WO``.
- ``/object/contact_wrenches`` (ContactWrenches, world): ``F_e``.
- ``/<p>/internal_wrench`` (WrenchStamped, grasp frame): ``F_int`` (rotated back to world).
- ``/object/wrench_command`` (WrenchStamped, object frame, about the CoM): ``wrench_cmd``.
- ``/position_controller/estimate`` (InertiaStamped): ``theta_hat``.
- ``/<p>/contribution`` (PlatformContribution): ``leg_length``, ``leg_velocity``, ``leg_force``,
  ``cond_H``, ``contrib_inertia``, ``contrib_bias``.
- ``/position_controller/leg_forces``, ``/internal_force_controller/leg_forces``
  (LegForces): ``leg_motion``, ``leg_internal``; ``/coordinator/leg_forces``: ``saturated``.
- ``/position_controller/state`` (ControllerState): ``v_cmd`` (output).
- ``/internal_force_controller/state`` (ControllerState): ``int_ref``, ``int_meas``, ``int_out``.

The other topics (``/clock``, ``/object/pose``, ``/<p>/grasp_wrench``, ``/<p>/legs``,
``/<p>/command``, ``/object/inertia_true``, ``/diagnostics``, ``/run_status``) repeat the same
data for people and tools that echo or plot them; :func:`read_bag` does not need them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import functools
import json
import math
import shutil
import struct
from collections.abc import Callable, Collection, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import (
    Connection,
    MessageDefinitionFormat,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import (
    CompressionFormat,
    CompressionMode,
    Reader,
    ReaderError,
    StoragePlugin,
    Writer,
)
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from tqdm import tqdm

from coop_stewart_sim import topics as tp
from coop_tools import cdr_block, scene, scene_stream
from coop_tools.metrics import jsonable, theta_true_series
from coop_tools.series import RunInfo, RunSeries
from coop_tools.workspace import ROOT

if TYPE_CHECKING:  # imported where used: reading a bag needs no compiled kernel
    from coop_stewart_sim.runtime import monitors as mon
    from scipy.spatial.transform import Rotation

__all__ = [
    "COND_H_WARN",
    "DIAGNOSTICS_PERIOD_STEPS",
    "FINAL_STATES",
    "LATCHED_TOPICS",
    "MSG_DIR",
    "OUTCOME_KEY",
    "QOS_LATCHED",
    "QOS_STREAM",
    "ROSBAG2_VERSION",
    "RUN_INFO",
    "RUN_INFO_TYPE",
    "STORAGE_PLUGINS",
    "BagError",
    "BagStream",
    "BagWriteError",
    "grasp_rotations",
    "iter_topic",
    "make_typestore",
    "message_counts",
    "message_writer",
    "open_run_bag",
    "open_writer",
    "read_bag",
    "run_info_from_json",
    "run_info_json",
    "write_bag",
]

#: The custom messages' sources; their types are named ``coop_stewart_msgs/msg/<Stem>``.
MSG_DIR = ROOT / "src" / "coop_stewart_msgs" / "msg"
MSG_PACKAGE = "coop_stewart_msgs"
#: Topic of the run description (std_msgs/String holding the JSON of RunInfo), once at step 0.
RUN_INFO = "/run_info"
RUN_INFO_TYPE = "std_msgs/msg/String"
#: /diagnostics is published every this many steps, at the last step and at a stop.
DIAGNOSTICS_PERIOD_STEPS = tp.DIAGNOSTICS_PERIOD_STEPS
#: The figures' reference line of cond(H) (moment rows scaled by the platform radius) (-).
COND_H_WARN = 100.0
#: custom_data key (metadata.yaml) of what a streamed run knows only at its end (JSON object,
#: merged into ``RunInfo.extra`` by read_bag): monitor events and summary, faults, wall time.
OUTCOME_KEY = "coop_run_outcome"
#: Node name in /run_status of a bag written by :func:`write_bag`.
STATUS_NODE = "embedded"
FINAL_STATES = ("FINISHED", "STOPPED", "FAULT")
STORAGE_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
ROSBAG2_VERSION: Literal[9] = 9
#: write_bag builds the messages of this many steps at a time (a multiple of the diagnostics
#: period), so that its memory does not grow with the run.
WRITE_CHUNK_STEPS = 10 * DIAGNOSTICS_PERIOD_STEPS
#: Depth of the offered KEEP_LAST QoS of the per-step topics.
QOS_DEPTH = 10
#: Tolerance, as a fraction of dt, on a header stamp being a whole number of steps.
STAMP_TOLERANCE_STEPS = 1e-3
#: rmw's "infinite" duration as rosbag2 (Jazzy) writes it into offered_qos_profiles.
_QOS_INFINITE = QosTime(sec=9223372036, nsec=854775807)
_NS_PER_S = 1_000_000_000
_ORTHONORMAL_TOL = 1e-6
_PROGRESS_CHUNK = 1000
_SATURATED = "#saturated"  # key of the saturation flags of /coordinator/leg_forces

F64 = NDArray[np.float64]


class BagError(ValueError):
    """A bag cannot be read as a run: missing path or topic, wrong type, inconsistent steps.

    The message names the path or the topic (and the step) that is wrong.
    """


class BagWriteError(OSError):
    """Writing a bag failed (disk full, I/O error); the message names the folder and what was
    saved (steps written and whether the file on disk is recoverable with ``scripts/coop
    recover``). ``steps_written`` is the number of steps handed to the writer before it failed.
    """

    def __init__(self, message: str, *, steps_written: int = 0) -> None:
        super().__init__(message)
        self.steps_written = steps_written


def open_writer(path: Path, storage: str) -> Writer:
    """An open rosbags Writer at the new directory ``path``: mcap with zstd chunk compression
    (what rosbag2's ``zstd_fast`` mcap preset writes; rosbags, mcap and ``ros2 bag`` read it),
    sqlite3 uncompressed (rosbags has no storage-side compression for it).

    Raises:
        ValueError: unknown ``storage``.
        OSError: ``path`` cannot be created (it exists, no space, no permission).
    """
    if storage not in STORAGE_PLUGINS:
        raise ValueError(f"storage {storage!r} is not one of {sorted(STORAGE_PLUGINS)}")
    writer = Writer(path, version=ROSBAG2_VERSION, storage_plugin=STORAGE_PLUGINS[storage])
    if storage == "mcap":
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    writer.open()
    return writer


#: An MCAP message record's opcode, length, channel id, sequence, log and publish time.
_MCAP_MESSAGE = struct.Struct("<BQHIQQ")
#: Bytes of a message record after its opcode and length, before the data.
_MCAP_MESSAGE_FIELDS = 2 + 4 + 8 + 8
#: rosbags' McapWriter closes the open chunk once it holds more than this many bytes.
_MCAP_CHUNK_BYTES = 2**20


def message_writer(writer: Writer) -> Callable[[Connection, int, bytes | memoryview], None]:
    """``writer.write`` for the hot paths (the recorder, the embedded bag's steps).

    For mcap without per-message compression (what :func:`open_writer` opens), this appends the
    very record rosbags' ``McapWriter.write`` appends to the open chunk (and keeps its times,
    index, statistics and the writer's counts and times), in one ``struct`` call: rosbags' own costs
    about 15 us a message here (a membership test over every connection, six small writes),
    and a run writes 20 or more messages a step. ``tests/unit/test_bag.py`` holds the two
    bags byte for byte equal. Anything else (sqlite3) gets ``writer.write`` itself.
    """
    storage: Any = writer.storage  # rosbags' McapWriter (its fields are not in StorageWriter)
    if (
        storage is None
        or type(storage).__name__ != "McapWriter"
        or writer.compression_mode == CompressionMode.MESSAGE
    ):
        return writer.write
    pack, fields, counts = _MCAP_MESSAGE.pack, _MCAP_MESSAGE_FIELDS, writer.counts
    stats = storage.channel_stats
    known = {c.id: c for c in writer.connections}

    def write(connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        cid = connection.id
        if known.get(cid) is not connection:  # added after this was made, or not the
            writer.write(connection, timestamp, data)  # writer's: rosbags decides
            known[cid] = connection
            return
        if timestamp < storage.message_start_time:
            storage.message_start_time = timestamp
        if timestamp > storage.message_end_time:
            storage.message_end_time = timestamp
        if timestamp < writer.min_timestamp:
            writer.min_timestamp = timestamp
        if timestamp > writer.max_timestamp:
            writer.max_timestamp = timestamp
        stats[cid] += 1
        chunk = storage.chunk
        if timestamp < chunk.message_start_time:
            chunk.message_start_time = timestamp
        if timestamp > chunk.message_end_time:
            chunk.message_end_time = timestamp
        bio = chunk.bio
        chunk.msgs[cid].append((timestamp, bio.tell()))
        bio.write(pack(0x05, fields + len(data), cid, 0, timestamp, timestamp))
        bio.write(data)
        counts[cid] += 1
        if bio.tell() > _MCAP_CHUNK_BYTES:
            storage.close_chunk()

    return write


def _qos(durability: QosDurability, depth: int) -> Qos:
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE,
        durability=durability,
        deadline=_QOS_INFINITE,
        lifespan=_QOS_INFINITE,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_QOS_INFINITE,
        avoid_ros_namespace_conventions=False,
    )


#: Per-step topics: reliable, volatile. Run description and status: reliable, latched.
QOS_STREAM = _qos(QosDurability.VOLATILE, QOS_DEPTH)
QOS_LATCHED = _qos(QosDurability.TRANSIENT_LOCAL, 1)
#: Topics offered latched (transient local, depth 1).
LATCHED_TOPICS = frozenset({RUN_INFO, tp.RUN_STATUS, scene.TF_STATIC})


@functools.cache
def make_typestore() -> Typestore:
    """ROS 2 Jazzy types plus ``coop_stewart_msgs`` parsed from :data:`MSG_DIR` (cached).

    Raises:
        BagError: :data:`MSG_DIR` holds no ``.msg`` file or one does not parse.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    files = sorted(MSG_DIR.glob("*.msg"))
    if not files:
        raise BagError(f"no .msg file in {MSG_DIR}")
    types: dict[str, Any] = {}
    for path in files:
        try:
            types.update(get_types_from_msg(path.read_text(), f"{MSG_PACKAGE}/msg/{path.stem}"))
        except TypesysError as exc:
            raise BagError(f"{path}: {exc}") from exc
    store.register(types)
    return store


def grasp_rotations(info: RunInfo) -> F64:
    """``R_OG`` of every grasp, (N,3,3): ``info.extra["R_OG"]`` ((3,3) or (N,3,3)) or identity.

    Raises:
        ValueError: ``R_OG`` has another shape or is not a rotation.
    """
    n = len(info.platforms)
    raw = info.extra.get("R_OG")
    if raw is None:
        return np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    R = np.asarray(raw, dtype=np.float64)
    if R.shape == (3, 3):
        R = np.broadcast_to(R, (n, 3, 3)).copy()
    if R.shape != (n, 3, 3):
        raise ValueError(
            f"RunInfo.extra['R_OG'] has shape {R.shape}, expected (3, 3) or ({n}, 3, 3)"
        )
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
    if err > _ORTHONORMAL_TOL or np.any(np.linalg.det(R) < 0.0):
        raise ValueError(f"RunInfo.extra['R_OG'] is not a rotation (|R^T R - I| = {err:.3g})")
    return R


def _rotate(R: F64, wrench: F64, *, transpose: bool) -> F64:
    """Rotate force and moment of ``wrench`` (...,6) by ``R`` (...,3,3) or by ``R^T``."""
    sub = "...ji,...j->...i" if transpose else "...ij,...j->...i"
    out = np.empty_like(wrench)
    out[..., :3] = np.einsum(sub, R, wrench[..., :3])
    out[..., 3:] = np.einsum(sub, R, wrench[..., 3:])
    return out


def _rotations(q: F64, name: str) -> Rotation:
    from scipy.spatial.transform import Rotation  # here: its import takes 0.7 s

    norms = np.linalg.norm(q, axis=-1)
    if q.shape[0] and not np.all(norms > 0.0):
        k = int(np.argmin(norms > 0.0))
        raise ValueError(f"RunSeries.{name}[{k}] is not a quaternion: {q[k].tolist()}")
    return Rotation.from_quat(q)


def _check_shapes(series: RunSeries) -> None:
    k, n = series.n_steps, series.n_platforms
    expected = {
        "t": (k,),
        "p_W": (k, 3),
        "q_WO": (k, 4),
        "v_W": (k, 3),
        "w_W": (k, 3),
        "acc_W": (k, 6),
        "p_d_W": (k, 3),
        "q_d_WO": (k, 4),
        "F_e": (k, n, 6),
        "F_int": (k, n, 6),
        "wrench_cmd": (k, 6),
        "theta_hat": (k, 7),
        "leg_length": (k, n, 6),
        "leg_velocity": (k, n, 6),
        "leg_force": (k, n, 6),
        "leg_motion": (k, n, 6),
        "leg_internal": (k, n, 6),
        "saturated": (k, n, 6),
        "cond_H": (k, n),
        "contrib_inertia": (k, n, 6, 6),
        "contrib_bias": (k, n, 6),
        "v_cmd": (k, 6),
        "int_ref": (k, n, 6),
        "int_meas": (k, n, 6),
        "int_out": (k, n, 6),
    }
    for name, shape in expected.items():
        got = np.shape(getattr(series, name))
        if got != shape:
            raise ValueError(f"RunSeries.{name} has shape {got}, expected {shape}")


def open_run_bag(
    writer: Writer, store: Typestore, info: RunInfo, *, with_scene: bool
) -> dict[str, Connection]:
    """The connections of a run bag just opened, each with its offered QoS (latched:
    ``/run_info``, ``/run_status``, ``/tf_static``): ``/run_info``, ``run_topics``, and with
    ``with_scene`` the 3D scene's topics; ``/run_info`` is written at t = 0. The embedded run's bag
    (:class:`BagStream`) and the recorder's (``coop_tools.bag_writer``) open theirs with it."""
    all_topics = {RUN_INFO: RUN_INFO_TYPE, **tp.run_topics(info.platforms)}
    if with_scene:
        all_topics.update(
            {t: scene_stream.SCENE_TOPICS[t] for t in (scene.TF_STATIC, scene.SCENE, scene.TF)}
        )
    conns: dict[str, Connection] = {}
    for topic, msgtype in all_topics.items():
        qos = QOS_LATCHED if topic in LATCHED_TOPICS else QOS_STREAM
        conns[topic] = writer.add_connection(
            topic, msgtype, typestore=store, offered_qos_profiles=[qos]
        )
    String = store.types[RUN_INFO_TYPE]
    writer.write(
        conns[RUN_INFO], 0, store.serialize_cdr(String(run_info_json(info)), RUN_INFO_TYPE)
    )
    return conns


def run_info_json(info: RunInfo) -> str:
    """The ``/run_info`` text of a run: JSON of ``dataclasses.asdict(info)`` (arrays as lists)."""

    def default(value: object) -> object:
        if isinstance(value, np.ndarray):
            return value.tolist()
        if isinstance(value, np.generic):
            return value.item()
        raise TypeError(f"RunInfo field of type {type(value).__name__} is not JSON serialisable")

    return json.dumps(dataclasses.asdict(info), default=default)


def run_info_from_json(text: str) -> RunInfo:
    """Inverse of :func:`run_info_json`; keys unknown to RunInfo go to ``extra``.

    Raises:
        BagError: not JSON, not an object, a required key is missing or has the wrong type.
    """
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BagError(f"{RUN_INFO}: not JSON: {exc}") from exc
    if not isinstance(raw, dict):
        raise BagError(f"{RUN_INFO}: expected a JSON object, got {type(raw).__name__}")
    fields = {f.name: f for f in dataclasses.fields(RunInfo)}
    required = [n for n, f in fields.items() if f.default is dataclasses.MISSING]
    required = [n for n in required if fields[n].default_factory is dataclasses.MISSING]
    if missing := [n for n in required if n not in raw]:
        raise BagError(f"{RUN_INFO}: missing keys {missing}")
    extra = dict(raw.get("extra") or {})
    extra.update({k: v for k, v in raw.items() if k not in fields})  # newer writers' keys
    try:
        return RunInfo(
            scenario=str(raw["scenario"]),
            law=str(raw["law"]),
            dt_s=float(raw["dt_s"]),
            duration_s=float(raw["duration_s"]),
            steps=int(raw["steps"]),
            platforms=tuple(str(p) for p in raw["platforms"]),
            grasp_O_m=tuple((float(r[0]), float(r[1]), float(r[2])) for r in raw["grasp_O_m"]),
            leg_min_m=tuple(float(x) for x in raw["leg_min_m"]),
            leg_max_m=tuple(float(x) for x in raw["leg_max_m"]),
            force_continuous_N=tuple(float(x) for x in raw["force_continuous_N"]),
            force_peak_N=tuple(float(x) for x in raw["force_peak_N"]),
            theta_true=tuple(float(x) for x in raw["theta_true"]),
            mode=str(raw["mode"]),
            scenario_yaml=str(raw.get("scenario_yaml", "")),
            extra=extra,
        )
    except (TypeError, ValueError, IndexError) as exc:
        raise BagError(f"{RUN_INFO}: malformed RunInfo: {exc}") from exc


# --------------------------------------------------------------------------------------------
# writing


class BagStream:
    """A run bag written as the run goes: :meth:`write` takes its steps block by block,
    :meth:`close` ends it with the run's final status. Memory does not grow with the run.

    The bag is the one :func:`write_bag` writes of the whole series (it is this class over one
    block): every topic of ``run_topics(info.platforms)`` gets one message per step
    (``/diagnostics``: what :meth:`add_diagnostics` was given, the nodes' monitor statuses of
    the steps they publish them at; ``/run_status`` RUNNING at step 0 and the final state at
    the last step), ``/run_info`` at
    step 0 (written when the stream opens, so that a cut bag is readable), the 3D scene
    (``/scene``, ``/tf``, ``/tf_static``) at its rate. Record timestamps are the sim time of the
    step (ns). The last step handed over is held back until the next block or :meth:`close`,
    which knows it is the last one. ``theta_true(a, b)`` gives the true object parameters of
    steps ``a..b-1`` ((b - a, 7), ``/object/inertia_true``); by default they come from ``info``
    (:func:`~coop_tools.metrics.theta_true_series`). ``steps_expected`` (default
    ``info.steps``) is only used in the message of a failed write.

    Raises (constructor):
        FileExistsError: ``path`` exists.
        ValueError: unknown ``storage``; ``RunInfo.extra['R_OG']`` is not a rotation.
        BagWriteError: ``path`` cannot be created (nothing was saved).
    """

    def __init__(
        self,
        path: Path | str,
        info: RunInfo,
        *,
        storage: str = "mcap",
        theta_true: Callable[[int, int], F64] | None = None,
        steps_expected: int | None = None,
    ) -> None:
        path = Path(path)
        if storage not in STORAGE_PLUGINS:
            raise ValueError(f"storage {storage!r} is not one of {sorted(STORAGE_PLUGINS)}")
        if path.exists():
            raise FileExistsError(f"{path} exists already; a bag is written to a new directory")
        grasp_rotations(info)  # a bad R_OG is refused before anything is created
        self.path = path
        self.info = info
        self._store = make_typestore()
        self._theta_true = theta_true or _theta_from_info(info)
        self._diag: dict[int, list[tuple[str, list[mon.DiagnosticStatus]]]] = {}
        self._expected = info.steps if steps_expected is None else int(steps_expected)
        self._scene = scene_stream.BagScene.of(info, self._store)
        try:
            self._writer = open_writer(path, storage)
        except OSError as exc:
            raise BagWriteError(
                f"cannot create the bag {path}: {_os_reason(exc)}; nothing was saved"
            ) from None
        self._open = True
        self.steps_handed = 0  # steps given to write()
        self.steps_written = 0  # steps whose messages went to the writer
        self._ctx: RunSeries | None = None  # the last steps handed over (held one included)
        self._ctx_k0 = 0  # the step of _ctx's row 0
        with self._guard():
            self._conns = open_run_bag(
                self._writer, self._store, info, with_scene=self._scene is not None
            )

    @property
    def is_open(self) -> bool:
        """True until :meth:`close`, :meth:`abort` or a failed write."""
        return self._open

    def write(self, block: RunSeries, k0: int) -> None:
        """Hand over steps ``k0 .. k0 + block.n_steps - 1`` (row 0 of ``block`` is step ``k0``).

        Raises:
            ValueError: the stream is closed; ``k0`` is not the next step; an array of
                ``block`` has the wrong shape or a quaternion is zero (the bag is removed).
            BagWriteError: the disk is full or another I/O error; what reached the disk is
                left in place for ``scripts/coop recover``.
        """
        if not self._open:
            raise ValueError(f"the bag {self.path} is closed")
        if k0 != self.steps_handed:
            raise ValueError(f"block starts at step {k0}, expected step {self.steps_handed}")
        with self._guard():
            if len(block.info.platforms) != len(self.info.platforms):
                raise ValueError(
                    f"block has {len(block.info.platforms)} platforms, the bag "
                    f"{len(self.info.platforms)}"
                )
            _check_shapes(block)
            m = block.n_steps
            for c0 in range(0, m, WRITE_CHUNK_STEPS):
                self._add(_steps(block, c0, min(c0 + WRITE_CHUNK_STEPS, m)))

    def close(
        self,
        final_state: str = "FINISHED",
        final_message: str = "",
        *,
        extra: dict[str, Any] | None = None,
    ) -> Path:
        """Write the last step with ``final_state`` (one of :data:`FINAL_STATES`) and close.

        A run without any step (a fault before the first one) gets its final ``/run_status`` at
        t = 0. ``extra``: what the run knows only at its end (monitor events, wall time, ...),
        stored as JSON in the bag's metadata (``custom_data`` key :data:`OUTCOME_KEY`);
        :func:`read_bag` adds it to ``RunInfo.extra``. Returns the bag's path.

        Raises:
            ValueError: unknown ``final_state``; the stream is closed.
            BagWriteError: as :meth:`write`.
        """
        if final_state not in FINAL_STATES:
            raise ValueError(f"final_state {final_state!r} is not one of {FINAL_STATES}")
        if not self._open:
            raise ValueError(f"the bag {self.path} is closed")
        with self._guard():
            if self._ctx is None:
                self._empty_run(final_state, final_message)
            else:
                final = (final_state, final_message)
                self._emit(self._ctx, self._ctx_k0, self.steps_handed, final)
            self._unfinished_step_diagnostics()
            if extra:
                text = json.dumps(jsonable(extra), sort_keys=True, allow_nan=False)
                self._writer.set_custom_data(OUTCOME_KEY, text)
            self._writer.close()
            self._open = False
        return self.path

    def abort(self) -> None:
        """Stop without closing: the bag folder is removed (a bag without metadata is none)."""
        if self._open:
            self._open = False
            with contextlib.suppress(OSError):
                self._writer.abort()
            shutil.rmtree(self.path, ignore_errors=True)

    @contextlib.contextmanager
    def _guard(self) -> Iterator[None]:
        """OSError -> BagWriteError (the part on disk is kept); anything else removes the bag."""
        try:
            yield
        except OSError as exc:
            # Disk full or an I/O error: keep what reached the disk (recoverable), say so.
            self._open = False
            with contextlib.suppress(OSError):
                self._writer.abort()
            raise BagWriteError(
                f"cannot write the bag {self.path}: {_os_reason(exc)}; {self.steps_written} of "
                f"{self._expected} steps were handed to the writer, what reached the disk is "
                f"recoverable with scripts/coop recover {self.path}",
                steps_written=self.steps_written,
            ) from None
        except BaseException:
            self.abort()
            raise

    def add_diagnostics(self, k: int, node: str, events: Sequence[mon.MonitorEvent]) -> None:
        """What ``node`` publishes on ``/diagnostics`` at step k (its monitor events; the
        embedded loop calls this as it runs, before the block that holds step k)."""
        from coop_stewart_sim.runtime.monitors import diagnostic_statuses

        self._diag.setdefault(k, []).append((node, diagnostic_statuses(node, events)))

    def _add(self, piece: RunSeries) -> None:
        """Take ``piece`` (the next steps); write all handed-over steps but the last."""
        window = piece if self._ctx is None else _concat(self._ctx, piece)
        w0 = self._ctx_k0 if self._ctx is not None else self.steps_handed
        self.steps_handed += piece.n_steps
        self._emit(window, w0, self.steps_handed - 1, None)
        # keep the held step and the step before it (its acc_W is in /object/state)
        keep = min(window.n_steps, 2)
        self._ctx = _copy(_steps(window, window.n_steps - keep, window.n_steps))
        self._ctx_k0 = w0 + window.n_steps - keep

    def _emit(self, window: RunSeries, w0: int, upto: int, final: tuple[str, str] | None) -> None:
        """Write steps ``steps_written .. upto-1`` from ``window`` (row 0 = step ``w0``)."""
        a = self.steps_written
        if upto <= a:
            return
        j0, j1 = a - w0, upto - w0
        plan = _message_plan(
            window, self._store, j0=j0, j1=j1, step0=w0, theta_true=self._theta_true(a, upto),
            final=final, monitor_diagnostics=self._diag,
        )  # fmt: skip
        for k in [k for k in self._diag if k < upto]:
            del self._diag[k]
        scene_plan = (
            {}
            if self._scene is None
            else self._scene.plan(window, j0, j1, w0, last=final is not None)
        )
        conns, serialize = self._conns, self._store.serialize_cdr
        write = message_writer(self._writer)
        every = [(conns[topic], rows) for topic, _, rows in plan.serialized(self._store)]
        t_ns = np.rint(np.asarray(window.t[j0:j1], dtype=np.float64) * _NS_PER_S).astype(np.int64)
        for k, stamp_ns in enumerate(t_ns.tolist()):
            for topic, msgtype, build in plan.before(k):
                write(conns[topic], stamp_ns, serialize(build(k), msgtype))
            for conn, rows in every:
                write(conn, stamp_ns, rows[k])
            for topic, msgtype, build in plan.after(k):
                write(conns[topic], stamp_ns, serialize(build(k), msgtype))
            for topic, msgtype, build in scene_plan.get(a + k, ()):
                write(conns[topic], stamp_ns, serialize(build(a + k), msgtype))
            self.steps_written = a + k + 1

    def _unfinished_step_diagnostics(self) -> None:
        """/diagnostics of the step a monitor stopped (not completed, so in no block): the
        nodes published their reports of it before the run ended."""
        T: dict[str, Any] = dict(self._store.types)
        msgtype = tp.run_topics(self.info.platforms)[tp.DIAGNOSTICS]
        for k in sorted(self._diag):
            stamp_ns = round(k * self.info.dt_s * _NS_PER_S)
            stamp = T["builtin_interfaces/msg/Time"](stamp_ns // _NS_PER_S, stamp_ns % _NS_PER_S)
            for _node, statuses in self._diag[k]:
                raw = self._store.serialize_cdr(_diagnostic_array(T, stamp, statuses), msgtype)
                self._writer.write(self._conns[tp.DIAGNOSTICS], stamp_ns, raw)
        self._diag.clear()

    def _empty_run(self, final_state: str, final_message: str) -> None:
        """The final /run_status of a run that completed no step (at t = 0)."""
        T: dict[str, Any] = dict(self._store.types)
        RunStatus = T[f"{MSG_PACKAGE}/msg/RunStatus"]
        header = T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](0, 0), tp.FRAME_WORLD)
        status = RunStatus(
            header, 0, getattr(RunStatus, final_state), STATUS_NODE, final_message, ""
        )
        status_type = tp.run_topics(self.info.platforms)[tp.RUN_STATUS]
        self._writer.write(
            self._conns[tp.RUN_STATUS], 0, self._store.serialize_cdr(status, status_type)
        )


def write_bag(
    series: RunSeries,
    path: Path | str,
    *,
    storage: str = "mcap",
    final_state: str = "FINISHED",
    final_message: str = "",
    monitor_diagnostics: Sequence[tuple[int, str, Sequence[mon.MonitorEvent]]] = (),
) -> Path:
    """Write ``series`` as a rosbag2 (version 9) bag at the new directory ``path``: a
    :class:`BagStream` given the whole series as one block. Returns ``path``.

    ``monitor_diagnostics``: ``(step, node, events)`` the nodes publish on ``/diagnostics``
    (what :func:`coop_tools.sim.simulate` hands its ``on_diagnostics``); none: no
    ``/diagnostics``.

    ``storage`` is ``"mcap"`` or ``"sqlite3"``; ``final_state`` one of :data:`FINAL_STATES`. A
    series without any step (a fault before the first one) gives a bag with ``/run_info`` and
    the final ``/run_status`` only.

    Raises:
        FileExistsError: ``path`` exists.
        BagWriteError: the disk is full or another I/O error while writing; what reached the
            disk is left in place for ``scripts/coop recover``.
        ValueError: unknown ``storage`` or ``final_state``; an array of ``series`` has the
            wrong shape, a quaternion is zero, ``RunInfo.extra['R_OG']`` is not a rotation.
    """
    path = Path(path)
    if storage not in STORAGE_PLUGINS:
        raise ValueError(f"storage {storage!r} is not one of {sorted(STORAGE_PLUGINS)}")
    if final_state not in FINAL_STATES:
        raise ValueError(f"final_state {final_state!r} is not one of {FINAL_STATES}")
    if path.exists():
        raise FileExistsError(f"{path} exists already; a bag is written to a new directory")
    _check_shapes(series)
    stream = BagStream(path, series.info, storage=storage, steps_expected=series.n_steps)
    for k, node, events in monitor_diagnostics:
        stream.add_diagnostics(k, node, events)
    stream.write(series, 0)
    return stream.close(final_state, final_message)


def _theta_from_info(info: RunInfo) -> Callable[[int, int], F64]:
    """``theta_true(a, b)`` from ``info``: its ``theta_true_series`` (converted once) or the
    constant ``theta_true``."""
    raw = info.extra.get("theta_true_series")
    if raw is None:
        row = np.asarray(info.theta_true, dtype=np.float64)
        return lambda a, b: np.tile(row, (b - a, 1))
    arr = theta_true_series(info, len(raw))

    def rows(a: int, b: int) -> F64:
        if b > arr.shape[0]:
            raise ValueError(
                f"RunInfo.extra['theta_true_series'] has {arr.shape[0]} rows, step {b - 1} asked"
            )
        return arr[a:b]

    return rows


def _concat(a: RunSeries, b: RunSeries) -> RunSeries:
    """The steps of ``a`` followed by those of ``b`` (new arrays; ``a``'s info)."""
    parts = {n: np.concatenate([v, getattr(b, n)]) for n, v in vars(a).items() if n != "info"}
    return RunSeries(info=a.info, **parts)


def _copy(series: RunSeries) -> RunSeries:
    return RunSeries(**{n: v if n == "info" else v.copy() for n, v in vars(series).items()})


def _os_reason(exc: OSError) -> str:
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "disk full (no space left on the device)"
    return exc.strerror or str(exc)


Builder = Callable[[int], object]
#: The numbers of one topic's messages as columns (field path -> rows) and constants (field
#: path -> the same numbers in every message), for :func:`coop_tools.cdr_block.encode`.
Columns = tuple[dict[str, Any], dict[str, Any]]


@dataclasses.dataclass
class _Plan:
    """Message builders: ``every`` step, and the occasional ones before/after them at step k.

    ``columns``: for a topic of ``every``, the numbers of its ``rows`` messages as columns, so
    that :meth:`serialized` encodes them all at once (the messages the builders make, byte for
    byte: tests/unit/test_derived_fast.py).
    """

    every: list[tuple[str, str, Builder]]
    first: dict[int, list[tuple[str, str, Builder]]]
    last: dict[int, list[tuple[str, str, Builder]]]
    rows: int = 0
    columns: dict[str, Callable[[], Columns]] = dataclasses.field(default_factory=dict)

    def before(self, k: int) -> list[tuple[str, str, Builder]]:
        return self.first.get(k, [])

    def after(self, k: int) -> list[tuple[str, str, Builder]]:
        return self.last.get(k, [])

    def serialized(self, store: Typestore) -> list[tuple[str, str, list[bytes]]]:
        """``(topic, msgtype, messages)`` of ``every``: the serialised messages of its rows.

        A topic with columns: its row-0 message, serialised by rosbags, is the template of all
        rows (the strings and sequence lengths of a topic do not change from row to row), its
        numbers are set from the columns. A topic without: each row built and serialised.
        """
        out: list[tuple[str, str, list[bytes]]] = []
        serialize = store.serialize_cdr
        for topic, msgtype, build in self.every:
            columns = self.columns.get(topic)
            if self.rows == 0:
                rows: list[bytes] = []
            elif columns is None:
                rows = [bytes(serialize(build(k), msgtype)) for k in range(self.rows)]
            else:
                template = bytes(serialize(build(0), msgtype))
                lay = cdr_block.layout(template, msgtype, store)
                per_row, constants = columns()
                rows = cdr_block.encode(template, lay, self.rows, per_row, constants)
            out.append((topic, msgtype, rows))
        return out


def _diagnostic_array(
    T: Mapping[str, Any], stamp: Any, statuses: Sequence[mon.DiagnosticStatus]
) -> Any:
    """The ``diagnostic_msgs/DiagnosticArray`` of one node's statuses (rosbags' classes ``T``;
    the nodes publish the same through ``nodes.convert.monitor_diagnostics``)."""
    KeyValue = T["diagnostic_msgs/msg/KeyValue"]
    return T["diagnostic_msgs/msg/DiagnosticArray"](
        T["std_msgs/msg/Header"](stamp, tp.FRAME_WORLD),
        [
            T["diagnostic_msgs/msg/DiagnosticStatus"](
                st.level, st.name, st.message, st.hardware_id,
                [KeyValue(key, value) for key, value in st.values],
            )
            for st in statuses
        ],
    )  # fmt: skip


def _steps(series: RunSeries, k0: int, k1: int) -> RunSeries:
    """Steps ``k0..k1-1`` of ``series`` as views (no copy)."""
    parts = {n: v if n == "info" else v[k0:k1] for n, v in vars(series).items()}
    return RunSeries(**parts)


def _message_plan(
    window: RunSeries,
    store: Typestore,
    *,
    j0: int,
    j1: int,
    step0: int,
    theta_true: F64,
    final: tuple[str, str] | None,
    topics: Collection[str] | None = None,
    leg_command: F64 | None = None,
    monitor_diagnostics: Mapping[int, Sequence[tuple[str, Sequence[mon.DiagnosticStatus]]]]
    | None = None,
) -> _Plan:
    """Precompute the derived arrays of rows ``j0..j1-1`` of ``window`` (row j is the run's
    step ``step0 + j``); return per-topic builders of their messages, indexed from 0 at row
    ``j0``. ``theta_true``: the true parameters of those rows; ``final``: (state, message) when
    row ``j1 - 1`` is the run's last step.

    ``topics``: build only these (default: every topic of the run, ``/diagnostics`` and
    ``/run_status`` included); the recorder asks for the people-facing ones
    (:data:`PEOPLE_TOPICS`), which it writes from the step-tagged messages it records.
    ``leg_command``: (rows, N, 6) forces of ``/<p>/command`` and ``/coordinator/leg_forces``
    (default ``window.leg_force``, the applied forces: the embedded run's commands).
    ``monitor_diagnostics``: run step -> ``(node, statuses)`` the nodes publish on
    ``/diagnostics`` at that step (none given: no ``/diagnostics``).

    Row ``j0 - 1`` is context: the acceleration of the step before (``/object/state`` carries
    it); ``window`` must hold it unless it starts at step 0.
    """
    k0 = step0 + j0  # the run's step of row j0
    series = _steps(window, j0, j1)
    T: dict[str, Any] = dict(store.types)  # message classes
    Time = T["builtin_interfaces/msg/Time"]
    Header = T["std_msgs/msg/Header"]
    V3 = T["geometry_msgs/msg/Vector3"]
    Point = T["geometry_msgs/msg/Point"]
    Quat = T["geometry_msgs/msg/Quaternion"]
    Pose = T["geometry_msgs/msg/Pose"]
    Wrench = T["geometry_msgs/msg/Wrench"]
    Clock = T["rosgraph_msgs/msg/Clock"]
    PoseStamped = T["geometry_msgs/msg/PoseStamped"]
    WrenchStamped = T["geometry_msgs/msg/WrenchStamped"]
    Inertia = T["geometry_msgs/msg/Inertia"]
    InertiaStamped = T["geometry_msgs/msg/InertiaStamped"]
    JointState = T["sensor_msgs/msg/JointState"]
    Twist = T["geometry_msgs/msg/Twist"]
    Accel = T["geometry_msgs/msg/Accel"]
    ObjectState = T[f"{MSG_PACKAGE}/msg/ObjectState"]
    ContactWrenches = T[f"{MSG_PACKAGE}/msg/ContactWrenches"]
    LegForces = T[f"{MSG_PACKAGE}/msg/LegForces"]
    Contribution = T[f"{MSG_PACKAGE}/msg/PlatformContribution"]
    ControllerState = T[f"{MSG_PACKAGE}/msg/ControllerState"]
    RunStatus = T[f"{MSG_PACKAGE}/msg/RunStatus"]

    info = series.info
    K, N = series.n_steps, series.n_platforms
    platforms = info.platforms
    all_topics = tp.run_topics(platforms)
    wanted = set(all_topics if topics is None else topics)
    f64 = functools.partial(np.ascontiguousarray, dtype=np.float64)

    t_ns = np.rint(f64(series.t) * _NS_PER_S).astype(np.int64)
    stamps = [Time(int(s // _NS_PER_S), int(s % _NS_PER_S)) for s in t_ns.tolist()]
    W, O = tp.FRAME_WORLD, tp.FRAME_OBJECT
    grasp_frames = [tp.grasp_frame(pn) for pn in platforms]
    base_frames = [tp.base_frame(pn) for pn in platforms]
    legs = tp.leg_names()
    no_bools = np.zeros(0, dtype=np.bool_)

    def want(*names: str) -> bool:
        return any(n in wanted for n in names)

    def per_platform(what: str) -> list[str]:
        return [tp.platform_topic(pn, what) for pn in platforms]

    def wrench(w: list[float]) -> object:
        return Wrench(V3(w[0], w[1], w[2]), V3(w[3], w[4], w[5]))

    def pose(pos: list[float], q: list[float]) -> object:
        return Pose(Point(pos[0], pos[1], pos[2]), Quat(q[0], q[1], q[2], q[3]))

    def inertia_msg(k: int, frame: str, th: list[float]) -> object:
        com = V3(0.0, 0.0, 0.0)
        return InertiaStamped(
            Header(stamps[k], frame), Inertia(th[0], com, th[1], th[2], th[3], th[4], th[5], th[6])
        )

    every: list[tuple[str, str, Builder]] = []
    columns: dict[str, Callable[[], Columns]] = {}
    sec, nsec = np.divmod(t_ns, _NS_PER_S)
    header = {"header.stamp.sec": sec, "header.stamp.nanosec": nsec}
    steps = k0 + np.arange(K, dtype=np.int64)

    def stepped(**cols: Any) -> Columns:
        return {**header, "step": steps, **cols}, {}

    def stamped(**cols: Any) -> Columns:
        return {**header, **cols}, {}

    def add(topic: str, build: Builder, cols: Callable[[], Columns] | None = None) -> None:
        if topic in wanted:
            every.append((topic, all_topics[topic], build))
            if cols is not None:
                columns[topic] = cols

    p, q = f64(series.p_W), f64(series.q_WO)
    p_l, q_l = p.tolist(), q.tolist()
    need_R = want(*per_platform("grasp_wrench"), *per_platform("internal_wrench"))
    need_rot = need_R or want(tp.OBJECT_WRENCH_COMMAND, tp.POSITION_STATE)
    rot = _rotations(f64(series.q_WO), "q_WO") if need_rot else None
    add(
        tp.CLOCK,
        lambda k: Clock(stamps[k]),
        lambda: ({"clock.sec": sec, "clock.nanosec": nsec}, {}),
    )
    if want(tp.OBJECT_STATE):
        v, w = f64(series.v_W), f64(series.w_W)
        v_l, w_l = v.tolist(), w.tolist()
        acc_before = np.zeros((1, 6)) if k0 == 0 else f64(window.acc_W[j0 - 1 : j0])
        acc_prev_a = np.vstack([acc_before, f64(series.acc_W)[:-1]])
        acc_prev = acc_prev_a.tolist()
        add(
            tp.OBJECT_STATE,
            lambda k: ObjectState(
                Header(stamps[k], W),
                k0 + k,
                pose(p_l[k], q_l[k]),
                Twist(V3(*v_l[k]), V3(*w_l[k])),
                Accel(V3(*acc_prev[k][:3]), V3(*acc_prev[k][3:])),
            ),
            lambda: stepped(pose=np.hstack([p, q]), twist=np.hstack([v, w]), accel=acc_prev_a),
        )
    add(
        tp.OBJECT_POSE,
        lambda k: PoseStamped(Header(stamps[k], W), pose(p_l[k], q_l[k])),
        lambda: stamped(pose=np.hstack([p, q])),
    )
    p_d_a, q_d_a = f64(series.p_d_W), f64(series.q_d_WO)
    pd_l, qd_l = p_d_a.tolist(), q_d_a.tolist()
    add(
        tp.OBJECT_POSE_DESIRED,
        lambda k: PoseStamped(Header(stamps[k], W), pose(pd_l[k], qd_l[k])),
        lambda: stamped(pose=np.hstack([p_d_a, q_d_a])),
    )
    if want(tp.OBJECT_CONTACT_WRENCHES):
        F_e_W_a = f64(series.F_e)
        F_e_W = F_e_W_a.tolist()
        add(
            tp.OBJECT_CONTACT_WRENCHES,
            lambda k: ContactWrenches(
                Header(stamps[k], W), k0 + k, [wrench(w) for w in F_e_W[k]], grasp_frames
            ),
            lambda: stepped(wrench=F_e_W_a),
        )
    if need_R:
        assert rot is not None
        R_WO = rot.as_matrix().reshape(K, 3, 3)
        R_WG = np.einsum("kab,nbc->knac", R_WO, grasp_rotations(info))
        F_e_G_a = _rotate(R_WG, f64(series.F_e), transpose=True)
        F_int_G_a = _rotate(R_WG, f64(series.F_int), transpose=True)
        F_e_G, F_int_G = F_e_G_a.tolist(), F_int_G_a.tolist()
    command_src = series.leg_force if leg_command is None else leg_command[j0:j1]
    command = f64(command_src).reshape(K, 6 * N)
    saturated = np.ascontiguousarray(series.saturated, dtype=np.bool_).reshape(K, 6 * N)
    leg_len, leg_vel = f64(series.leg_length), f64(series.leg_velocity)
    leg_force = f64(series.leg_force)

    def add_platform(i: int) -> None:
        pn, gf, bf = platforms[i], grasp_frames[i], base_frames[i]
        legs_i = slice(6 * i, 6 * i + 6)

        def grasp_wrench(k: int) -> object:
            return WrenchStamped(Header(stamps[k], gf), wrench(F_e_G[k][i]))

        def internal_wrench(k: int) -> object:
            return WrenchStamped(Header(stamps[k], gf), wrench(F_int_G[k][i]))

        def platform_command(k: int) -> object:
            return LegForces(
                Header(stamps[k], bf), k0 + k, "command", command[k, legs_i], saturated[k, legs_i]
            )

        def joint_state(k: int) -> object:
            return JointState(
                Header(stamps[k], bf), legs, leg_len[k, i], leg_vel[k, i], leg_force[k, i]
            )

        def contribution(k: int) -> object:
            return Contribution(
                Header(stamps[k], gf),
                k0 + k,
                i + 1,
                inertia[k, i],
                bias[k, i],
                leg_len[k, i],
                leg_vel[k, i],
                leg_force[k, i],
                cond[k][i],
            )

        add(
            tp.platform_topic(pn, "grasp_wrench"),
            grasp_wrench,
            lambda: stamped(wrench=F_e_G_a[:, i]),
        )
        add(
            tp.platform_topic(pn, "internal_wrench"),
            internal_wrench,
            lambda: stamped(wrench=F_int_G_a[:, i]),
        )
        add(
            tp.platform_topic(pn, "command"),
            platform_command,
            lambda: stepped(force=command[:, legs_i], saturated=saturated[:, legs_i]),
        )
        add(
            tp.platform_topic(pn, "legs"),
            joint_state,
            lambda: stamped(position=leg_len[:, i], velocity=leg_vel[:, i], effort=leg_force[:, i]),
        )
        add(
            tp.platform_topic(pn, "contribution"),
            contribution,
            lambda: (
                {
                    **stepped()[0],
                    "apparent_inertia": inertia[:, i],
                    "bias_wrench": bias[:, i],
                    "leg_length": leg_len[:, i],
                    "leg_velocity": leg_vel[:, i],
                    "leg_force": leg_force[:, i],
                    "cond_h": cond_a[:, i],
                },
                {"platform": i + 1},
            ),
        )

    inertia = f64(series.contrib_inertia).reshape(K, N, 36)
    bias = f64(series.contrib_bias)
    cond_a = f64(series.cond_H)
    cond = cond_a.tolist()
    for i in range(N):
        add_platform(i)
    if want(tp.OBJECT_WRENCH_COMMAND):
        assert rot is not None
        R_WO_c = rot.as_matrix().reshape(K, 3, 3)
        cmd_O_a = _rotate(R_WO_c, f64(series.wrench_cmd), transpose=True)
        cmd_O = cmd_O_a.tolist()
        add(
            tp.OBJECT_WRENCH_COMMAND,
            lambda k: WrenchStamped(Header(stamps[k], O), wrench(cmd_O[k])),
            lambda: stamped(wrench=cmd_O_a),
        )
    theta_true_a, theta_hat_a = f64(theta_true), f64(series.theta_hat)
    theta_true_l, theta_hat = theta_true_a.tolist(), theta_hat_a.tolist()

    def inertia_columns(th: F64) -> Columns:
        # Inertia: m, com (x, y, z), ixx, ixy, ixz, iyy, iyz, izz; the builders' com is zero
        return stamped(inertia=np.hstack([th[:, :1], np.zeros((K, 3)), th[:, 1:7]]))

    add(
        tp.OBJECT_INERTIA_TRUE,
        lambda k: inertia_msg(k, O, theta_true_l[k]),
        lambda: inertia_columns(theta_true_a),
    )
    add(
        tp.ESTIMATE,
        lambda k: inertia_msg(k, O, theta_hat[k]),
        lambda: inertia_columns(theta_hat_a),
    )
    if want(tp.POSITION_STATE):
        assert rot is not None
        rot_d = _rotations(f64(series.q_d_WO), "q_d_WO")
        rv = rot.as_rotvec().reshape(K, 3)
        rv_d = rot_d.as_rotvec().reshape(K, 3)
        rv_err = (rot * rot_d.inv()).as_rotvec().reshape(K, 3)
        p_d = f64(series.p_d_W)
        pos_ref = np.hstack([p_d, rv_d])
        pos_fb = np.hstack([p, rv])
        pos_err = np.hstack([p - p_d, rv_err])
        v_cmd = f64(series.v_cmd)
        th_hat = f64(series.theta_hat)
        w_cmd = f64(series.wrench_cmd)
        pos_names = ["x[m]", "y[m]", "z[m]", "rx[rad]", "ry[rad]", "rz[rad]"]
        add(
            tp.POSITION_STATE,
            lambda k: ControllerState(
                Header(stamps[k], W), k0 + k, pos_names, pos_ref[k], pos_fb[k], pos_err[k],
                v_cmd[k], th_hat[k], w_cmd[k],
            ),
            lambda: stepped(
                reference=pos_ref, feedback=pos_fb, error=pos_err, output=v_cmd, estimate=th_hat,
                wrench=w_cmd,
            ),
        )  # fmt: skip
    motion = f64(series.leg_motion).reshape(K, 6 * N)
    add(
        tp.MOTION_FORCES,
        lambda k: LegForces(Header(stamps[k], W), k0 + k, "motion", motion[k], no_bools),
        lambda: stepped(force=motion),
    )
    if want(tp.INTERNAL_STATE):
        int_ref = f64(series.int_ref).reshape(K, 6 * N)
        int_meas = f64(series.int_meas).reshape(K, 6 * N)
        int_out = f64(series.int_out).reshape(K, 6 * N)
        int_err = int_meas - int_ref
        wrench_units = ["fx[N]", "fy[N]", "fz[N]", "tx[N m]", "ty[N m]", "tz[N m]"]
        int_names = [f"{pn}.{u}" for pn in platforms for u in wrench_units]
        no_values = np.zeros(0, dtype=np.float64)
        add(
            tp.INTERNAL_STATE,
            lambda k: ControllerState(
                Header(stamps[k], W), k0 + k, int_names, int_ref[k], int_meas[k], int_err[k],
                int_out[k], no_values, no_values,
            ),
            lambda: stepped(reference=int_ref, feedback=int_meas, error=int_err, output=int_out),
        )  # fmt: skip
    internal = f64(series.leg_internal).reshape(K, 6 * N)
    add(
        tp.INTERNAL_FORCES,
        lambda k: LegForces(Header(stamps[k], W), k0 + k, "internal", internal[k], no_bools),
        lambda: stepped(force=internal),
    )
    add(
        tp.COMMAND_FORCES,
        lambda k: LegForces(Header(stamps[k], W), k0 + k, "command", command[k], saturated[k]),
        lambda: stepped(force=command, saturated=saturated),
    )

    first: dict[int, list[tuple[str, str, Builder]]] = {}  # /run_info: BagStream writes it
    last: dict[int, list[tuple[str, str, Builder]]] = {}

    def status(state: int, message: str) -> Builder:
        return lambda k: RunStatus(Header(stamps[k], W), k0 + k, state, STATUS_NODE, message, "")

    def diagnostics(statuses: Sequence[mon.DiagnosticStatus]) -> Builder:
        return lambda k: _diagnostic_array(T, stamps[k], statuses)

    # What each node published on /diagnostics at these steps (the embedded loop judges each
    # role's share as its node does: coop_tools.sim), one message per node.
    if want(tp.DIAGNOSTICS) and monitor_diagnostics:
        for k in range(k0, k0 + K):
            for _node, statuses in monitor_diagnostics.get(k, ()):
                last.setdefault(k - k0, []).append(
                    (tp.DIAGNOSTICS, all_topics[tp.DIAGNOSTICS], diagnostics(statuses))
                )
    if k0 == 0 and want(tp.RUN_STATUS):
        last.setdefault(0, []).append(
            (tp.RUN_STATUS, all_topics[tp.RUN_STATUS], status(RunStatus.RUNNING, ""))
        )
    if final is not None and want(tp.RUN_STATUS):
        final_state, final_message = final
        last.setdefault(K - 1, []).append(
            (
                tp.RUN_STATUS,
                all_topics[tp.RUN_STATUS],
                status(getattr(RunStatus, final_state), final_message),
            )
        )
    return _Plan(every=every, first=first, last=last, rows=K, columns=columns)


# --------------------------------------------------------------------------------------------
# reading


def _open_reader(path: Path) -> Reader:
    if not path.exists():
        raise BagError(f"bag not found: {path}")
    try:
        reader = Reader(path)
        reader.open()
    except (ReaderError, FileNotFoundError, OSError, KeyError, TypeError, ValueError) as exc:
        raise BagError(f"not a readable rosbag2 bag: {path} ({exc})") from exc
    return reader


def message_counts(path: Path | str) -> dict[str, int]:
    """Number of messages per topic of the bag at ``path`` (directory, ``.mcap`` or ``.db3``).

    Raises:
        BagError: ``path`` does not exist or is not a bag.
    """
    reader = _open_reader(Path(path))
    try:
        return {topic: info.msgcount for topic, info in reader.topics.items()}
    finally:
        reader.close()


class _Deserializers:
    """Deserialise each connection with the bag's own definition, else with make_typestore()."""

    def __init__(self, connections: Sequence[Connection]) -> None:
        types: dict[str, Any] = {}
        for conn in connections:
            if conn.msgdef.format != MessageDefinitionFormat.MSG or not conn.msgdef.data:
                continue
            try:
                types.update(get_types_from_msg(conn.msgdef.data, conn.msgtype))
            except TypesysError:
                continue  # fall back to make_typestore() for this type
        self.bag_store = get_typestore(Stores.EMPTY)
        if types:
            try:
                self.bag_store.register(types)
            except TypesysError:
                self.bag_store = get_typestore(Stores.EMPTY)

    def store(self, msgtype: str) -> Typestore:
        """The typestore that defines ``msgtype``: the bag's own definition, else ours."""
        store = self.bag_store if msgtype in self.bag_store.fielddefs else make_typestore()
        if msgtype not in store.fielddefs:
            raise BagError(f"message type {msgtype} is unknown (no definition in the bag)")
        return store

    def __call__(self, msgtype: str) -> Callable[[bytes], Any]:
        return functools.partial(_deserialize, self.store(msgtype), msgtype)


def _deserialize(store: Typestore, msgtype: str, raw: bytes) -> Any:
    return store.deserialize_cdr(raw, msgtype)


class _Column:
    """Rows of one topic keyed by step; :meth:`contiguous` checks them, :meth:`array` orders."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        self.steps: list[int] = []
        self.rows: list[Any] = []
        self._block: tuple[NDArray[np.int64], F64] | None = None

    def add(self, step: int, row: Any) -> None:
        self.steps.append(step)
        self.rows.append(row)

    def add_block(self, steps: NDArray[Any], rows: NDArray[Any]) -> None:
        """All the topic's rows at once (one row per entry of ``steps``)."""
        self._block = (np.asarray(steps, dtype=np.int64), np.asarray(rows, dtype=np.float64))

    def _steps(self) -> NDArray[np.int64]:
        return self._block[0] if self._block is not None else np.asarray(self.steps, np.int64)

    def empty(self) -> bool:
        return self._steps().size == 0

    def contiguous(self) -> int:
        """Number of steps 0..n-1 present; BagError on a duplicate or a gap before the last."""
        steps = self._steps()
        if not steps.size:
            return 0
        uniq, counts = np.unique(steps, return_counts=True)
        if np.any(counts > 1):
            raise BagError(f"{self.topic}: step {int(uniq[np.argmax(counts > 1)])} appears twice")
        if uniq[0] != 0:
            raise BagError(f"{self.topic}: first step is {int(uniq[0])}, not 0")
        if uniq[-1] + 1 != uniq.size:
            gap = int(np.argmax(uniq != np.arange(uniq.size)))
            raise BagError(
                f"{self.topic}: step {gap} is missing but later steps (up to {int(uniq[-1])}) "
                "are present (message loss)"
            )
        return int(uniq.size)

    def array(self, n: int) -> F64:
        """Rows of steps 0..n-1 as one float array (n, ...)."""
        order = np.argsort(self._steps(), kind="stable")[:n]
        if self._block is not None:
            return self._block[1][order]
        return np.asarray([self.rows[j] for j in order.tolist()], dtype=np.float64)


def _xyz(v: Any) -> tuple[float, float, float]:
    return (v.x, v.y, v.z)


def _wrench_row(w: Any) -> tuple[float, ...]:
    f, t = w.force, w.torque
    return (f.x, f.y, f.z, t.x, t.y, t.z)


def _stamped_wrench_handler(
    col: _Column, stamp_step: Callable[[str, Any], int]
) -> Callable[[Any], None]:
    def handle(m: Any) -> None:
        col.add(stamp_step(col.topic, m.header), _wrench_row(m.wrench))

    return handle


def _sized(topic: str, values: Any, size: int, what: str) -> Any:
    if len(values) != size:
        raise BagError(f"{topic}: {what} has {len(values)} entries, expected {size}")
    return values


class _Blocks:
    """The rows :func:`_read`'s handlers make, read for all of a topic's messages at once at
    the offsets of their one layout (:mod:`coop_tools.cdr_block`). :meth:`read` returns False
    when the messages do not share a layout, or the layout fails a check a handler makes (a
    size, the grasp frames): the handlers then read them one by one and name what is wrong."""

    def __init__(self, info: RunInfo, dt_ns: float) -> None:
        self.n = len(info.platforms)
        self.dt_ns = dt_ns
        self.grasp_frames = [tp.grasp_frame(p) for p in info.platforms]
        internal = [tp.platform_topic(p, "internal_wrench") for p in info.platforms]
        contributions = [tp.platform_topic(p, "contribution") for p in info.platforms]
        n6 = 6 * self.n
        sized = _Blocks._sized
        self.rows: dict[str, tuple[bool, Callable[[Any, Any], list[Any] | None]]] = {
            # topic -> (steps from the stamps, not the step field; (layout, column) -> the
            # row's parts)
            tp.OBJECT_STATE: (False, lambda lay, c: [c("pose"), c("twist"), c("accel")]),
            tp.OBJECT_POSE_DESIRED: (True, lambda lay, c: [c("pose")]),
            tp.OBJECT_CONTACT_WRENCHES: (
                False,
                lambda lay, c: sized(lay, c, "wrench", self.n) if "frame_id" in lay.sizes else None,
            ),
            tp.OBJECT_WRENCH_COMMAND: (True, lambda lay, c: [c("wrench")]),
            tp.ESTIMATE: (True, _Blocks._inertia),
            tp.OBJECT_INERTIA_TRUE: (True, _Blocks._inertia),
            tp.MOTION_FORCES: (False, lambda lay, c: sized(lay, c, "force", n6)),
            tp.INTERNAL_FORCES: (False, lambda lay, c: sized(lay, c, "force", n6)),
            tp.COMMAND_FORCES: (False, lambda lay, c: sized(lay, c, "force", n6)),
            tp.POSITION_STATE: (False, lambda lay, c: sized(lay, c, "output", 6)),
            tp.INTERNAL_STATE: (
                False,
                lambda lay, c: sized(lay, c, "reference", n6, "feedback", n6, "output", n6),
            ),
            **{t: (True, lambda lay, c: [c("wrench")]) for t in internal},
            **{
                t: (False, lambda lay, c: [c(f) for f in _CONTRIBUTION_FIELDS])
                for t in contributions
            },
        }

    @staticmethod
    def _inertia(_lay: Any, c: Callable[[str], NDArray[Any]]) -> list[NDArray[Any]]:
        return [c(f"inertia.{f}") for f in ("m", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")]

    @staticmethod
    def _sized(
        lay: cdr_block.Layout, c: Callable[[str], NDArray[Any]], *spec: Any
    ) -> list[NDArray[Any]] | None:
        """The sequences ``name, size, ...`` of the layout, None if one has another size."""
        parts = []
        for name, size in zip(spec[::2], spec[1::2], strict=True):
            if lay.sizes.get(name) != size:
                return None
            parts.append(c(name))
        return parts

    def read(
        self,
        topic: str,
        msgtype: str,
        raws: list[bytes],
        store: Typestore,
        columns: dict[str, _Column],
        true_col: _Column,
    ) -> bool:
        spec = self.rows.get(topic)
        got = cdr_block.decode(raws, msgtype, store) if spec is not None and raws else None
        if spec is None or got is None:
            return False
        lay, buf = got

        def c(field: str) -> NDArray[Any]:
            return cdr_block.column(lay, buf, field).reshape(len(raws), -1)

        n6, flags = 6 * self.n, None
        try:
            parts = spec[1](lay, c)
            if parts is None:
                return False
            if topic == tp.COMMAND_FORCES:
                n_sat = lay.sizes.get("saturated", 0)
                if n_sat not in (0, n6):
                    return False
                flags = c("saturated") if n_sat else np.zeros((len(raws), n6))
            if spec[0]:
                sec, ns = c("header.stamp.sec")[:, 0], c("header.stamp.nanosec")[:, 0]
                stamp_ns = sec.astype(np.int64) * _NS_PER_S + ns.astype(np.int64)
                steps = _stamp_steps(topic, stamp_ns, self.dt_ns)
            else:
                steps = c("step")[:, 0]
        except (KeyError, cdr_block.LayoutError):
            return False  # a field missing or of another type: the handler names it
        rows = np.hstack(parts)
        if topic == tp.OBJECT_CONTACT_WRENCHES:  # (N, 6) a row, in the run's grasp order
            frames = [lay.strings[f"frame_id.{i}"] for i in range(lay.sizes["frame_id"])]
            rows = rows.reshape(len(raws), self.n, 6)
            if (
                frames
                and sorted(frames) == sorted(self.grasp_frames)
                and frames != self.grasp_frames
            ):
                rows = rows[:, [frames.index(f) for f in self.grasp_frames]]
        (true_col if topic == tp.OBJECT_INERTIA_TRUE else columns[topic]).add_block(steps, rows)
        if flags is not None:
            columns[topic + _SATURATED].add_block(steps, flags)
        return True


def _stamp_steps(topic: str, stamp_ns: NDArray[np.int64], dt_ns: float) -> NDArray[np.int64]:
    """The steps of stamps (ns) that are whole steps of ``dt_ns`` (ties to even).

    Raises:
        BagError: a stamp is more than :data:`STAMP_TOLERANCE_STEPS` from a whole step.
    """
    x = stamp_ns / dt_ns
    k = np.rint(x)
    bad = np.abs(x - k) > STAMP_TOLERANCE_STEPS
    if np.any(bad):
        raise BagError(
            f"{topic}: stamp {int(stamp_ns[np.argmax(bad)])} ns is not a whole step of {dt_ns:g} ns"
        )
    return k.astype(np.int64)


#: Whether :func:`read_bag` reads a topic's messages as one block when they share a layout (the
#: tests compare it with the reading one by one).
_BLOCK_READ = True
#: The fields of a contribution's row, in order (61 numbers).
_CONTRIBUTION_FIELDS = (
    "apparent_inertia", "bias_wrench", "leg_length", "leg_velocity", "leg_force", "cond_h",
)  # fmt: skip


def read_bag(path: Path | str, *, progress: bool = False) -> RunSeries:
    """Read the run bag at ``path`` (directory, ``.mcap`` or ``.db3``) into a :class:`RunSeries`.

    Steps are matched by step index; a run that stopped early (some per-step topics shorter than
    others) is truncated to the last step that every per-step topic holds. Wrenches recorded in
    grasp or object frames are rotated back to world. ``progress`` shows a tqdm bar.

    Raises:
        BagError: ``path`` is missing or not a bag; ``/run_info`` or a per-step topic listed in
            the module docstring is missing or has another type; a topic skips or repeats a
            step; a message has the wrong number of entries.
    """
    path = Path(path)
    reader = _open_reader(path)
    try:
        return _read(reader, path, progress)
    finally:
        reader.close()


def _read(reader: Reader, path: Path, progress: bool) -> RunSeries:
    by_topic: dict[str, Connection] = {}
    for conn in reader.connections:
        by_topic.setdefault(conn.topic, conn)
    deserializers = _Deserializers(reader.connections)

    def connection(topic: str, msgtype: str) -> Connection:
        conn = by_topic.get(topic)
        if conn is None:
            raise BagError(f"{path}: required topic {topic} is missing")
        if conn.msgtype != msgtype:
            raise BagError(f"{path}: topic {topic} has type {conn.msgtype}, expected {msgtype}")
        return conn

    info_conn = connection(RUN_INFO, RUN_INFO_TYPE)
    decode_info = deserializers(RUN_INFO_TYPE)
    text = None
    for _, _, raw in reader.messages(connections=[info_conn]):
        text = decode_info(raw).data
        break
    if text is None:
        raise BagError(f"{path}: topic {RUN_INFO} has no message")
    info = _with_outcome(run_info_from_json(text), reader, path)
    if not (math.isfinite(info.dt_s) and info.dt_s > 0.0):
        raise BagError(f"{RUN_INFO}: dt_s = {info.dt_s} is not a positive number")
    N = len(info.platforms)
    dt_ns = info.dt_s * _NS_PER_S
    topics = tp.run_topics(info.platforms)

    def stamp_step(topic: str, header: Any) -> int:
        stamp_ns = int(header.stamp.sec) * _NS_PER_S + int(header.stamp.nanosec)
        return int(_stamp_steps(topic, np.array([stamp_ns], np.int64), dt_ns)[0])

    handlers: dict[str, Callable[[Any], None]] = {}
    columns: dict[str, _Column] = {}

    def column(topic: str, key: str = "") -> _Column:
        columns[key or topic] = _Column(topic)
        return columns[key or topic]

    state = column(tp.OBJECT_STATE)

    def on_state(m: Any) -> None:
        po, tw, ac = m.pose, m.twist, m.accel
        o = po.orientation
        row = (
            *_xyz(po.position), o.x, o.y, o.z, o.w,
            *_xyz(tw.linear), *_xyz(tw.angular), *_xyz(ac.linear), *_xyz(ac.angular),
        )  # fmt: skip
        state.add(m.step, row)

    handlers[tp.OBJECT_STATE] = on_state
    desired = column(tp.OBJECT_POSE_DESIRED)

    def on_desired(m: Any) -> None:
        po = m.pose
        o = po.orientation
        desired.add(
            stamp_step(tp.OBJECT_POSE_DESIRED, m.header), (*_xyz(po.position), o.x, o.y, o.z, o.w)
        )

    handlers[tp.OBJECT_POSE_DESIRED] = on_desired
    contact = column(tp.OBJECT_CONTACT_WRENCHES)
    grasp_frames = [tp.grasp_frame(p) for p in info.platforms]

    def on_contact(m: Any) -> None:
        wrenches = _sized(tp.OBJECT_CONTACT_WRENCHES, m.wrench, N, "wrench")
        frames = list(m.frame_id)
        if frames and sorted(frames) == sorted(grasp_frames) and frames != grasp_frames:
            wrenches = [wrenches[frames.index(f)] for f in grasp_frames]
        contact.add(m.step, [_wrench_row(w) for w in wrenches])

    handlers[tp.OBJECT_CONTACT_WRENCHES] = on_contact
    command_obj = column(tp.OBJECT_WRENCH_COMMAND)
    handlers[tp.OBJECT_WRENCH_COMMAND] = lambda m: command_obj.add(
        stamp_step(tp.OBJECT_WRENCH_COMMAND, m.header), _wrench_row(m.wrench)
    )
    estimate = column(tp.ESTIMATE)

    def on_estimate(m: Any) -> None:
        i = m.inertia
        row = (i.m, i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz)
        estimate.add(stamp_step(tp.ESTIMATE, m.header), row)

    handlers[tp.ESTIMATE] = on_estimate
    # optional: the true parameters (they change when a fault changes the payload)
    true_col = _Column(tp.OBJECT_INERTIA_TRUE)
    true_conn = by_topic.get(tp.OBJECT_INERTIA_TRUE)
    if true_conn is not None and true_conn.msgtype == topics[tp.OBJECT_INERTIA_TRUE]:

        def on_true(m: Any) -> None:
            i = m.inertia
            row = (i.m, i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz)
            true_col.add(stamp_step(tp.OBJECT_INERTIA_TRUE, m.header), row)

        handlers[tp.OBJECT_INERTIA_TRUE] = on_true

    def leg_forces(topic: str, with_saturation: bool) -> None:
        col = column(topic)
        sat = column(topic, topic + _SATURATED) if with_saturation else None

        def on_legs(m: Any) -> None:
            col.add(m.step, _sized(topic, m.force, 6 * N, "force"))
            if sat is not None:
                flags = m.saturated if len(m.saturated) else np.zeros(6 * N, dtype=np.bool_)
                sat.add(m.step, _sized(topic, flags, 6 * N, "saturated"))

        handlers[topic] = on_legs

    leg_forces(tp.MOTION_FORCES, False)
    leg_forces(tp.INTERNAL_FORCES, False)
    leg_forces(tp.COMMAND_FORCES, True)
    pos_state = column(tp.POSITION_STATE)
    handlers[tp.POSITION_STATE] = lambda m: pos_state.add(
        m.step, _sized(tp.POSITION_STATE, m.output, 6, "output")
    )
    int_state = column(tp.INTERNAL_STATE)

    def on_int_state(m: Any) -> None:
        parts = [
            _sized(tp.INTERNAL_STATE, v, 6 * N, name)
            for name, v in (("reference", m.reference), ("feedback", m.feedback))
        ]
        out = _sized(tp.INTERNAL_STATE, m.output, 6 * N, "output")
        int_state.add(m.step, np.concatenate([*parts, out]))

    handlers[tp.INTERNAL_STATE] = on_int_state
    internal_w: list[_Column] = []
    contrib: list[_Column] = []
    for p in info.platforms:
        t_int = tp.platform_topic(p, "internal_wrench")
        col_int = column(t_int)
        internal_w.append(col_int)
        handlers[t_int] = _stamped_wrench_handler(col_int, stamp_step)
        t_con = tp.platform_topic(p, "contribution")
        col_con = column(t_con)
        contrib.append(col_con)

        def on_contrib(m: Any, c: _Column = col_con) -> None:
            row = np.concatenate(
                [
                    m.apparent_inertia,
                    m.bias_wrench,
                    m.leg_length,
                    m.leg_velocity,
                    m.leg_force,
                    [m.cond_h],
                ]
            )
            c.add(m.step, _sized(c.topic, row, 36 + 4 * 6 + 1, "fields"))

        handlers[t_con] = on_contrib

    conns = [connection(topic, topics[topic]) for topic in handlers]
    raws: dict[str, list[bytes]] = {conn.topic: [] for conn in conns}
    total = sum(conn.msgcount for conn in conns)
    with tqdm(
        total=total, desc=f"reading {path.name}", unit="msg", disable=not progress, leave=False
    ) as bar:
        n_read = 0
        try:
            for conn, _, raw in reader.messages(connections=conns):
                raws[conn.topic].append(raw)
                n_read += 1
                if n_read % _PROGRESS_CHUNK == 0:
                    bar.update(_PROGRESS_CHUNK)
        except ReaderError as exc:
            raise BagError(f"{path}: cannot read message {n_read}: {exc}") from exc
        bar.update(n_read - bar.n)
    blocks = _Blocks(info, dt_ns)
    for conn in conns:
        topic = conn.topic
        store = deserializers.store(conn.msgtype)
        if _BLOCK_READ and blocks.read(topic, conn.msgtype, raws[topic], store, columns, true_col):
            continue
        decode = functools.partial(_deserialize, store, conn.msgtype)
        handle = handlers[topic]
        done = 0
        try:
            for raw in raws[topic]:
                handle(decode(raw))
                done += 1
        except (SerdeError, AttributeError, TypeError, IndexError) as exc:
            # a corrupt message, or a definition in the bag that lacks a field this reader needs
            raise BagError(f"{path}: topic {topic}: cannot decode message {done}: {exc}") from exc

    n_state = state.contiguous()
    K = min(col.contiguous() for col in columns.values())
    if K == 0:
        empty = next(c.topic for c in columns.values() if c.empty())
        raise BagError(f"{path}: topic {empty} has no message, the bag holds no complete step")
    return _assemble(_with_true_series(info, true_col, K), K, n_state, columns, internal_w, contrib)


def _with_outcome(info: RunInfo, reader: Reader, path: Path) -> RunInfo:
    """``info`` with the run's outcome (metadata ``custom_data`` :data:`OUTCOME_KEY`) added."""
    # rosbags' Reader has no accessor of its own for custom_data: its storage's metadata has
    metadata = getattr(getattr(reader, "storage", None), "metadata", None)
    custom = getattr(metadata, "custom", None) or {}
    text = custom.get(OUTCOME_KEY)
    if not text:
        return info
    try:
        outcome = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BagError(f"{path}: metadata {OUTCOME_KEY} is not JSON: {exc}") from exc
    if not isinstance(outcome, dict):
        raise BagError(f"{path}: metadata {OUTCOME_KEY} is not a JSON object")
    return dataclasses.replace(info, extra={**info.extra, **outcome})


def _with_true_series(info: RunInfo, true_col: _Column, K: int) -> RunInfo:
    """``info`` with ``extra["theta_true_series"]`` from ``/object/inertia_true`` when the true
    parameters change during the run and ``/run_info`` does not hold them already."""
    if "theta_true_series" in info.extra or true_col.empty():
        return info
    try:
        if true_col.contiguous() < K:
            return info
    except BagError:
        return info  # an optional topic with a gap: the constant theta_true stands
    rows = true_col.array(K)
    if np.array_equal(rows, np.tile(np.asarray(info.theta_true, dtype=np.float64), (K, 1))):
        return info
    return dataclasses.replace(info, extra={**info.extra, "theta_true_series": rows.tolist()})


def _assemble(
    info: RunInfo,
    K: int,
    n_state: int,
    columns: dict[str, _Column],
    internal_w: list[_Column],
    contrib: list[_Column],
) -> RunSeries:
    from scipy.spatial.transform import Rotation  # here: its import takes 0.7 s

    N = len(info.platforms)
    series = RunSeries.allocate(info, K)
    series.t[:] = np.arange(K, dtype=np.float64) * info.dt_s
    st = columns[tp.OBJECT_STATE].array(min(n_state, K + 1))
    series.p_W[:] = st[:K, 0:3]
    series.q_WO[:] = st[:K, 3:7]
    series.v_W[:] = st[:K, 7:10]
    series.w_W[:] = st[:K, 10:13]
    series.acc_W[:] = np.nan
    series.acc_W[: st.shape[0] - 1] = st[1:, 13:19]
    des = columns[tp.OBJECT_POSE_DESIRED].array(K)
    series.p_d_W[:] = des[:, 0:3]
    series.q_d_WO[:] = des[:, 3:7]
    series.F_e[:] = columns[tp.OBJECT_CONTACT_WRENCHES].array(K)
    R_WO = Rotation.from_quat(series.q_WO).as_matrix().reshape(K, 3, 3)
    R_WG = np.einsum("kab,nbc->knac", R_WO, grasp_rotations(info))
    F_int_G = np.stack([c.array(K) for c in internal_w], axis=1)
    series.F_int[:] = _rotate(R_WG, F_int_G, transpose=False)
    series.wrench_cmd[:] = _rotate(
        R_WO, columns[tp.OBJECT_WRENCH_COMMAND].array(K), transpose=False
    )
    series.theta_hat[:] = columns[tp.ESTIMATE].array(K)
    series.leg_motion[:] = columns[tp.MOTION_FORCES].array(K).reshape(K, N, 6)
    series.leg_internal[:] = columns[tp.INTERNAL_FORCES].array(K).reshape(K, N, 6)
    sat = columns[tp.COMMAND_FORCES + _SATURATED].array(K)
    series.saturated[:] = sat.reshape(K, N, 6) != 0.0
    series.v_cmd[:] = columns[tp.POSITION_STATE].array(K)
    ints = columns[tp.INTERNAL_STATE].array(K).reshape(K, 3, N, 6)
    series.int_ref[:] = ints[:, 0]
    series.int_meas[:] = ints[:, 1]
    series.int_out[:] = ints[:, 2]
    con = np.stack([c.array(K) for c in contrib], axis=1)  # (K, N, 61)
    series.contrib_inertia[:] = con[:, :, 0:36].reshape(K, N, 6, 6)
    series.contrib_bias[:] = con[:, :, 36:42]
    series.leg_length[:] = con[:, :, 42:48]
    series.leg_velocity[:] = con[:, :, 48:54]
    series.leg_force[:] = con[:, :, 54:60]
    series.cond_H[:] = con[:, :, 60]
    return series


def iter_topic(path: Path | str, topic: str) -> Iterator[tuple[int, Any]]:
    """(record timestamp ns, decoded message) of one topic, for tools and tests.

    Raises:
        BagError: ``path`` is not a bag or has no ``topic``.
    """
    reader = _open_reader(Path(path))
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise BagError(f"{path}: topic {topic} is missing")
        deserializers = _Deserializers(reader.connections)
        decode = deserializers(conns[0].msgtype)
        for _, timestamp, raw in reader.messages(connections=conns):
            yield timestamp, decode(raw)
    finally:
        reader.close()
