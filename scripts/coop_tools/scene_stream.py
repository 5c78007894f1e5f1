"""Where the scene of :mod:`coop_tools.scene` comes from and goes to.

* :func:`scene_geometry` builds the :class:`~coop_tools.scene.SceneGeometry` of a scenario (the
  plant's platform models, grasps, the object box of its true inertia, the desired path);
  :func:`coop_tools.sim.run_info` stores it in ``RunInfo.extra["scene"]`` and
  :func:`geometry_of` reads it back from any run's ``RunInfo``.
* :class:`BagScene` gives the embedded bag writer its ``/scene``, ``/tf`` and ``/tf_static``
  messages piece by piece as the run streams (every :func:`~coop_tools.scene.scene_every` steps
  and at the last one, ``/tf_static`` once at step 0); :func:`bag_scene_plan` over a whole run.
* :class:`SceneStream` does the same in the multi-process recorder from the serialized messages it
  records: it reads the step from the header stamp in the CDR bytes of ``/object/state``,
  ``/object/contact_wrenches`` and ``/<p>/contribution`` and deserializes only the messages of
  scene steps, so the recorder stays off the lockstep's critical path.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from coop_stewart_sim.scenario import Scenario
from rosbags.typesys.store import Typestore

from coop_stewart_sim import topics as tp
from coop_tools import cdr
from coop_tools.scene import (
    SCENE,
    SCENE_TYPE,
    TF,
    TF_STATIC,
    TF_TYPE,
    scene_messages,
    static_transforms,
)
from coop_tools.scene_geometry import (
    DEFAULT_RATE_HZ,
    SceneError,
    SceneGeometry,
    StepData,
    box_from_inertia,
    scene_every,
)
from coop_tools.series import RunInfo, RunSeries

__all__ = [
    "SCENE_TOPICS",
    "BagScene",
    "SceneStream",
    "bag_scene_plan",
    "geometry_of",
    "scene_geometry",
]

#: Topics the scene adds to a run, with their types.
SCENE_TOPICS = {SCENE: SCENE_TYPE, TF: TF_TYPE, TF_STATIC: TF_TYPE}
#: Samples per second of sim time of the desired path line.
PATH_SAMPLES_PER_S = 20.0
#: Object CoM positions kept for the ``object_path`` line.
TRAIL_MAX = 400
_NS_PER_S = 1_000_000_000

Entry = tuple[str, str, Callable[[int], object]]


def scene_geometry(scn: Scenario) -> SceneGeometry:
    """The scene geometry of ``scn``: the plant's models, grasps, object box, desired path.

    The rate is ``scn.visualization.scene_rate_hz`` when the scenario has it, else
    :data:`~coop_tools.scene.DEFAULT_RATE_HZ`.

    Raises:
        SceneError: the object's inertia gives no box (see :func:`box_from_inertia`).
    """
    from coop_stewart_sim import build  # here: reading a bag needs no control package

    gps = build.grasped_platforms(scn)
    path = build.path(scn)
    n = max(2, math.ceil(scn.duration_s * PATH_SAMPLES_PER_S) + 1)
    desired = np.array([path.sample(t).p for t in np.linspace(0.0, scn.duration_s, n)])
    edges, axes = box_from_inertia(scn.object.mass_kg, scn.object.inertia_O_kg_m2)
    vis = getattr(scn, "visualization", None)
    rate = float(vis.scene_rate_hz) if vis is not None else DEFAULT_RATE_HZ
    return SceneGeometry(
        platforms=tuple(pc.name for pc in scn.platforms),
        base_center_W=np.array([pc.base_center_W_m for pc in scn.platforms], dtype=np.float64),
        base_joints_W=np.array([gp.model.base_joints_W for gp in gps]),
        platform_joints_P=np.array([gp.model.platform_joints_P for gp in gps]),
        grasp_O=np.array([gp.grasp_O for gp in gps]),
        R_OG=np.array([gp.R_OG for gp in gps]),
        leg_min_m=np.array([gp.model.leg_length_min for gp in gps]),
        force_peak_N=np.array([gp.model.force_peak_N for gp in gps]),
        box_size_O=edges,
        R_O_box=axes,
        desired_path_W=desired,
        rate_hz=rate,
    )


def geometry_of(info: RunInfo) -> SceneGeometry | None:
    """The scene geometry stored in ``info.extra["scene"]``, or None for a run without one.

    Raises:
        SceneError: ``extra["scene"]`` is there but malformed.
    """
    raw = info.extra.get("scene")
    return None if raw is None else SceneGeometry.from_dict(raw)


class BagScene:
    """Scene messages of a run handed over in pieces (the embedded bag writer's stream).

    :meth:`plan` takes rows ``j0..j1-1`` of a window of the run whose row 0 is step ``step0``
    and returns their messages by the run's step: every :func:`~coop_tools.scene.scene_every`
    steps and at the run's last step (``last``), ``/tf_static`` once at step 0. The object
    path of the ``object_path`` line carries over from piece to piece, so the messages do not
    depend on how the run was cut. Steps with a non-finite value (the last steps of a run that
    ended in FAULT) have no scene.
    """

    def __init__(self, geom: SceneGeometry, dt_s: float, store: Typestore) -> None:
        self.geom = geom
        self.store = store
        self.every = scene_every(geom.rate_hz, dt_s)
        self._trail: list[Any] = []  # p_W of the scene steps so far, the last TRAIL_MAX

    @classmethod
    def of(cls, info: RunInfo, store: Typestore) -> BagScene | None:
        """The scene of ``info``'s run, or None for a run without scene geometry.

        Raises:
            SceneError: the geometry is malformed.
        """
        geom = geometry_of(info)
        return None if geom is None else cls(geom, info.dt_s, store)

    def plan(
        self, window: RunSeries, j0: int, j1: int, step0: int, *, last: bool
    ) -> dict[int, list[Entry]]:
        """``{step: [(topic, type, build(step)), ...]}`` of rows ``j0..j1-1`` of ``window``
        (row j is step ``step0 + j``); ``last``: row ``j1 - 1`` is the run's last step."""
        plan: dict[int, list[Entry]] = {}
        if j1 <= j0:
            return plan
        rows = np.arange(j0, j1)
        pick = ((step0 + rows) % self.every == 0) | (last & (rows == j1 - 1))
        rows = rows[pick]
        p_W = np.asarray(window.p_W[rows], dtype=np.float64)
        finite = (
            np.isfinite(p_W).all(axis=1)
            & np.isfinite(window.q_WO[rows]).all(axis=1)
            & np.isfinite(window.leg_force[rows]).all(axis=(1, 2))
            & np.isfinite(window.F_e[rows]).all(axis=(1, 2))
        )
        for j, p, ok in zip(rows.tolist(), p_W, finite.tolist(), strict=True):
            if not ok:
                continue  # a step with a non-finite value (a run that ended in FAULT)
            self._trail.append(p)
            del self._trail[:-TRAIL_MAX]
            step = StepData(
                t_s=float(window.t[j]),
                p_W=p,
                q_WO=np.asarray(window.q_WO[j], dtype=np.float64),
                leg_force_N=np.asarray(window.leg_force[j], dtype=np.float64),
                F_e_W=np.asarray(window.F_e[j], dtype=np.float64),
                path_W=np.array(self._trail),
            )
            markers, tf = scene_messages(self.geom, step, self.store)
            plan[step0 + j] = [(SCENE, SCENE_TYPE, _const(markers)), (TF, TF_TYPE, _const(tf))]
        if step0 + j0 == 0:
            static = static_transforms(self.geom, self.store)
            plan.setdefault(0, []).insert(0, (TF_STATIC, TF_TYPE, lambda k: static))
        return plan


def _const(message: object) -> Callable[[int], object]:
    return lambda k: message


def bag_scene_plan(series: RunSeries, store: Typestore) -> dict[int, list[Entry]]:
    """Scene messages of a whole recorded run, by step: ``{k: [(topic, type, build(k)), ...]}``
    (:class:`BagScene` over all of it).

    Empty for a run without scene geometry (an old bag's RunInfo) or without steps; steps with
    a non-finite value (the last steps of a run that ended in FAULT) are left out.

    Raises:
        SceneError: the geometry is malformed.
    """
    scene = BagScene.of(series.info, store)
    if scene is None or series.n_steps == 0:
        return {}
    return scene.plan(series, 0, series.n_steps, 0, last=True)


class SceneStream:
    """Scene messages of the multi-process run, built from the bytes the recorder receives.

    :meth:`feed` takes every recorded ``(topic, data)``; once the object state, the contact
    wrenches and every platform's contribution of a scene step are in, it returns that step's
    serialized ``(topic, stamp_ns, bytes)`` for ``/scene`` and ``/tf`` (and ``/tf_static`` the
    first time). :meth:`static` is the ``/tf_static`` message for a latched publisher.
    """

    def __init__(self, info: RunInfo, store: Typestore) -> None:
        geom = geometry_of(info)
        if geom is None:
            raise SceneError("RunInfo has no scene geometry (extra['scene'])")
        self.geom = geom
        self.store = store
        self.dt_ns = info.dt_s * _NS_PER_S
        self.every = scene_every(geom.rate_hz, info.dt_s)
        self.last_step = info.steps - 1
        self._contrib = {
            tp.platform_topic(p, "contribution"): i for i, p in enumerate(info.platforms)
        }
        self._wanted = {tp.OBJECT_STATE, tp.OBJECT_CONTACT_WRENCHES, *self._contrib}
        self._pending: dict[int, dict[str, bytes]] = {}
        self._trail: list[list[float]] = []
        self._sent_static = False
        #: the scene's serialisers: the generated ones of coop_tools.cdr (a /scene of the
        #: paper run in 0.4 ms against rosbags' 1 ms; the same bytes, which the embedded
        #: bag, written by rosbags, checks in the tests)
        self._encode_scene = cdr.serialiser(SCENE_TYPE, store, kind="rosbags")
        self._encode_tf = cdr.serialiser(TF_TYPE, store, kind="rosbags")

    def static(self) -> bytes:
        return bytes(self.store.serialize_cdr(static_transforms(self.geom, self.store), TF_TYPE))

    def feed(self, topic: str, data: bytes) -> list[tuple[str, int, bytes]]:
        """Serialized scene messages completed by this message (usually none).

        A step whose data is not finite gives none.
        """
        if topic not in self._wanted:
            return []
        k = round(cdr.stamp_ns(data) / self.dt_ns)
        if k % self.every and k != self.last_step:
            return []
        parts = self._pending.setdefault(k, {})
        parts[topic] = bytes(data)
        if len(parts) < len(self._wanted):
            return []
        del self._pending[k]
        for old in [s for s in self._pending if s < k]:
            del self._pending[old]  # a step that never completed (message loss): skip it
        return self._build(k, parts)

    def _build(self, k: int, parts: dict[str, bytes]) -> list[tuple[str, int, bytes]]:
        de: Callable[[bytes, str], Any] = self.store.deserialize_cdr
        state = de(parts[tp.OBJECT_STATE], tp.run_topics([])[tp.OBJECT_STATE])
        cw = de(parts[tp.OBJECT_CONTACT_WRENCHES], tp.run_topics([])[tp.OBJECT_CONTACT_WRENCHES])
        n = len(self.geom.platforms)
        forces = np.zeros((n, 6))
        contrib_type = "coop_stewart_msgs/msg/PlatformContribution"
        for topic, i in self._contrib.items():
            forces[i] = de(parts[topic], contrib_type).leg_force
        order = list(cw.frame_id)
        F_e = np.array(
            [
                [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
                for w in cw.wrench
            ]
        )
        frames = [tp.grasp_frame(p) for p in self.geom.platforms]
        if sorted(order) == sorted(frames) and order != frames:
            F_e = F_e[[order.index(f) for f in frames]]
        pos, o = state.pose.position, state.pose.orientation
        p_W = [pos.x, pos.y, pos.z]
        q_WO = [o.x, o.y, o.z, o.w]
        if F_e.size != 6 * n or not np.isfinite([*p_W, *q_WO, *forces.ravel(), *F_e.ravel()]).all():
            return []  # a non-finite value (the run is ending in FAULT): no scene for this step
        self._trail.append(p_W)
        del self._trail[:-TRAIL_MAX]
        step = StepData(
            t_s=k * self.dt_ns / _NS_PER_S,
            p_W=np.array(p_W),
            q_WO=np.array(q_WO),
            leg_force_N=forces,
            F_e_W=F_e.reshape(n, 6),
            path_W=np.array(self._trail),
        )
        markers, tf = scene_messages(self.geom, step, self.store)
        stamp = round(k * self.dt_ns)
        out = []
        if not self._sent_static:
            out.append((TF_STATIC, stamp, self.static()))
            self._sent_static = True
        out.append((SCENE, stamp, self._encode_scene(markers)))
        out.append((TF, stamp, self._encode_tf(tf)))
        return out
