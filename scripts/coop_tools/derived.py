"""The people-facing topics of a multi-process run, written into its bag by the recorder.

At every step the nodes publish only their step-tagged messages
(:func:`coop_stewart_sim.nodes.graph.wiring`'s ``publishes``: what the lockstep needs, the
controller states, ``/diagnostics``); their standard-typed topics (``live``: ``/object/pose``,
``/<p>/legs``, the grasp and internal wrenches, the estimate, ...) go out only while someone
subscribes. The recorder writes the step-tagged messages as they come and hands each one to
:class:`DerivedTopics`, which keeps what it needs by step and, once steps are complete, decodes
them into a :class:`~coop_tools.series.RunSeries` block and returns the serialized
people-facing messages of those steps, built by the code that writes the embedded bag
(``coop_tools.bag``'s message plan): one writer for both kinds of bag.

Both ends work a block at a time (:mod:`coop_tools.cdr_block`): the step-tagged messages of a
block are read with numpy at the offsets of their one layout (a topic's strings and sequence
lengths do not change from step to step), and the plan encodes each people-facing topic's
messages at once into copies of one rosbags-serialised message. A block whose messages of a
topic differ in layout, or whose layout fails a check (frames, sizes), is decoded message by
message with rosbags, which raises the :class:`DerivedError` naming the topic and the step.

What each people-facing topic is derived from (step k, stamp ``t_k``):

- ``/clock``: ``t_k`` of every complete step (object_world's ``/clock`` on the topic is not
  recorded: :func:`coop_stewart_sim.nodes.graph.recorded_topics`);
- ``/object/pose``: ``/object/state`` k; ``/<p>/grasp_wrench``: ``/object/contact_wrenches``
  k in the grasp axes of state k (``R_WO R_OG``);
- ``/<p>/internal_wrench``: ``P F_e`` at state k
  (:func:`coop_stewart_sim.model.grasp.internal_wrench`, the function object_world's live topic
  calls);
- ``/object/pose_desired``, ``/position_controller/estimate``, ``/object/wrench_command``:
  ``/position_controller/state`` k (reference, ``estimate``, ``wrench``);
- ``/<p>/legs``: ``/<p>/contribution`` k; ``/coordinator/leg_forces``: every ``/<p>/command``
  k stacked;
- ``/object/inertia_true``: the scenario's true object and its payload faults
  (:func:`coop_tools.sim.true_theta_steps`, as the embedded run's bag).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from coop_stewart_sim.model.grasp import internal_wrench
from coop_stewart_sim.model.plant import GraspedPlatform
from coop_stewart_sim.nodes import graph
from numpy.typing import NDArray
from rosbags.typesys.store import Typestore
from scipy.spatial.transform import Rotation

from coop_stewart_sim import topics as tp
from coop_tools import bag, cdr, cdr_block
from coop_tools.series import RunInfo, RunSeries

__all__ = ["BLOCK_STEPS", "DerivedError", "DerivedTopics", "derived_topics", "source_topics"]

#: Complete steps are written this many at a time (and at every flush and at the end).
BLOCK_STEPS = 50
_NS_PER_S = 1_000_000_000
F64 = NDArray[np.float64]


class DerivedError(ValueError):
    """A recorded message cannot serve the people-facing topics (size, frame): names the topic
    and the step."""


def derived_topics(platforms: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """The topics the recorder writes: ``/clock`` and the people-facing ones (every node's
    ``Wiring.live``; :func:`coop_stewart_sim.nodes.graph.derived_topics`)."""
    return graph.derived_topics(graph.wiring(platforms))


def source_topics(platforms: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """The step-tagged topics they are derived from."""
    return (
        tp.OBJECT_STATE,
        tp.OBJECT_CONTACT_WRENCHES,
        tp.POSITION_STATE,
        *(tp.platform_topic(p, "contribution") for p in platforms),
        *(tp.platform_topic(p, "command") for p in platforms),
    )


class DerivedTopics:
    """The recorder's writer of the people-facing topics (see the module docstring).

    :meth:`feed` takes every recorded ``(topic, data)``; :meth:`take` returns
    ``(topic, stamp_ns, serialized)`` of the complete steps not yet taken (all of them with
    ``force``, else only once :data:`BLOCK_STEPS` are waiting). A step is complete when every
    one of :func:`source_topics` has delivered it; steps are taken in order, so a step that
    never completes (the run stopped inside it) ends what is derived.
    """

    def __init__(
        self,
        info: RunInfo,
        store: Typestore,
        *,
        grasped: list[GraspedPlatform],
        length_scale_m: float,
        theta_true: Callable[[int, int], F64],
        block_steps: int = BLOCK_STEPS,
        first_step: int = 0,
    ) -> None:
        """``first_step``: the first step to make (``scripts/coop recover`` makes only what a
        bag lacks); a block's messages depend on its own steps only, so they are those made
        from step 0 (``tests/unit/test_derived_fast.py``: blocks of any size)."""
        self.info = info
        self.store = store
        self.topics = derived_topics(info.platforms)
        self.types = tp.run_topics(info.platforms)
        self._grasped = grasped
        self._length_scale_m = float(length_scale_m)
        self._theta_true = theta_true
        self._block = int(block_steps)
        self._need = frozenset(source_topics(info.platforms))
        self._dt_ns = info.dt_s * _NS_PER_S
        self._pending: dict[int, dict[str, bytes]] = {}
        self._complete: list[dict[str, bytes]] = []
        self.next_step = max(0, int(first_step))  # the first step not yet complete
        self.steps_taken = self.next_step  # steps whose messages take() returned (or skipped)

    def feed(self, topic: str, data: bytes) -> None:
        """Keep ``data`` if a people-facing topic needs it (cheap: only its stamp is read)."""
        if topic not in self._need:
            return
        k = round(cdr.stamp_ns(data) / self._dt_ns)
        if k < self.next_step:
            return  # a step already complete (a repeated message): nothing new
        self._pending.setdefault(k, {})[topic] = bytes(data)
        while len(parts := self._pending.get(self.next_step, {})) == len(self._need):
            self._complete.append(parts)
            del self._pending[self.next_step]
            self.next_step += 1

    def waiting(self) -> int:
        """Complete steps not yet taken."""
        return len(self._complete)

    def take(self, *, force: bool = False) -> Iterator[tuple[str, int, bytes]]:
        """Serialized people-facing messages of the complete steps not yet taken.

        Raises:
            DerivedError: a message of those steps has the wrong size or frames.
        """
        if not self._complete or (not force and len(self._complete) < self._block):
            return iter(())
        steps, self._complete = self._complete, []
        k0 = self.steps_taken
        self.steps_taken += len(steps)
        return self._messages(k0, steps)

    # ------------------------------------------------------------------------- decoding
    def _messages(self, k0: int, steps: list[dict[str, bytes]]) -> Iterator[tuple[str, int, bytes]]:
        series, command = self._series(k0, steps)
        m = series.n_steps
        try:
            plan = bag._message_plan(
                series, self.store, j0=0, j1=m, step0=k0, theta_true=self._theta_true(k0, k0 + m),
                final=None, topics=self.topics, leg_command=command,
            )  # fmt: skip
        except ValueError as exc:  # a zero quaternion, a bad R_OG
            raise DerivedError(f"steps {k0}..{k0 + m - 1}: {exc}") from exc
        every = [(topic, rows) for topic, _, rows in plan.serialized(self.store)]
        t_ns = np.rint(series.t * _NS_PER_S).astype(np.int64).tolist()
        for k, stamp_ns in enumerate(t_ns):
            for topic, rows in every:
                yield topic, stamp_ns, rows[k]

    def _series(self, k0: int, steps: list[dict[str, bytes]]) -> tuple[RunSeries, F64]:
        """The block's RunSeries and leg commands: read from all its messages at once when
        each topic's messages share one layout that passes the checks, else message by message
        (which raises the DerivedError naming the topic and step)."""
        fast = self._series_block(k0, steps)
        return fast if fast is not None else self._series_each(k0, steps)

    def _series_block(self, k0: int, steps: list[dict[str, bytes]]) -> tuple[RunSeries, F64] | None:
        """:meth:`_series_each`'s values, read with numpy at the offsets of the block's one
        layout per topic (:mod:`coop_tools.cdr_block`); None when a topic's messages do not
        share a layout or the layout fails one of :meth:`_series_each`'s checks."""
        info, ty = self.info, self.types
        n, m = len(info.platforms), len(steps)
        blocks: dict[str, tuple[cdr_block.Layout, NDArray[np.uint8]]] = {}
        for topic in self._need:
            got = cdr_block.decode([parts[topic] for parts in steps], ty[topic], self.store)
            if got is None:
                return None
            blocks[topic] = got

        def col(topic: str, path: str) -> NDArray[Any]:
            lay, buf = blocks[topic]
            return cdr_block.column(lay, buf, path)

        cw = blocks[tp.OBJECT_CONTACT_WRENCHES][0]
        frames = [tp.grasp_frame(p) for p in info.platforms]
        got_frames = [cw.strings.get(f"frame_id.{i}") for i in range(cw.sizes["frame_id"])]
        if cw.sizes["wrench"] != n or got_frames != frames:
            return None
        ps = blocks[tp.POSITION_STATE][0]
        sizes = {"reference": 6, "output": 6, "estimate": 7, "wrench": 6}
        if any(ps.sizes[name] != size for name, size in sizes.items()):
            return None
        commands = [tp.platform_topic(p, "command") for p in info.platforms]
        for topic in commands:
            f = blocks[topic][0]
            if f.sizes["force"] != 6 or f.sizes["saturated"] not in (0, 6):
                return None
        s = RunSeries.allocate(info, m)
        s.t[:] = (k0 + np.arange(m)) * info.dt_s
        pose = col(tp.OBJECT_STATE, "pose")
        s.p_W[:] = pose[:, 0:3]
        s.q_WO[:] = pose[:, 3:7]
        twist = col(tp.OBJECT_STATE, "twist")
        s.v_W[:] = twist[:, 0:3]
        s.w_W[:] = twist[:, 3:6]
        s.F_e[:] = col(tp.OBJECT_CONTACT_WRENCHES, "wrench").reshape(m, n, 6)
        reference = col(tp.POSITION_STATE, "reference")
        s.p_d_W[:] = reference[:, 0:3]
        rv_d = reference[:, 3:6]
        s.v_cmd[:] = col(tp.POSITION_STATE, "output")
        s.theta_hat[:] = col(tp.POSITION_STATE, "estimate")
        s.wrench_cmd[:] = col(tp.POSITION_STATE, "wrench")
        command = np.zeros((m, n, 6))
        for i, p in enumerate(info.platforms):
            topic = tp.platform_topic(p, "contribution")
            s.contrib_inertia[:, i] = col(topic, "apparent_inertia").reshape(m, 6, 6)
            s.contrib_bias[:, i] = col(topic, "bias_wrench")
            s.leg_length[:, i] = col(topic, "leg_length")
            s.leg_velocity[:, i] = col(topic, "leg_velocity")
            s.leg_force[:, i] = col(topic, "leg_force")
            s.cond_H[:, i] = col(topic, "cond_h")[:, 0]
            command[:, i] = col(commands[i], "force")
            if blocks[commands[i]][0].sizes["saturated"]:
                s.saturated[:, i] = col(commands[i], "saturated")
        return self._finish(s, rv_d), command

    def _series_each(self, k0: int, steps: list[dict[str, bytes]]) -> tuple[RunSeries, F64]:
        info, ty = self.info, self.types
        de: Callable[[bytes, str], Any] = self.store.deserialize_cdr
        n, m = len(info.platforms), len(steps)
        s = RunSeries.allocate(info, m)
        command = np.zeros((m, n, 6))
        rv_d = np.zeros((m, 3))
        frames = [tp.grasp_frame(p) for p in info.platforms]
        contribs = [tp.platform_topic(p, "contribution") for p in info.platforms]
        commands = [tp.platform_topic(p, "command") for p in info.platforms]
        s.t[:] = (k0 + np.arange(m)) * info.dt_s
        for j, parts in enumerate(steps):
            k = k0 + j
            topic = tp.OBJECT_STATE
            try:
                st = de(parts[topic], ty[topic])
                po, tw = st.pose, st.twist
                o = po.orientation
                s.p_W[j] = (po.position.x, po.position.y, po.position.z)
                s.q_WO[j] = (o.x, o.y, o.z, o.w)
                s.v_W[j] = (tw.linear.x, tw.linear.y, tw.linear.z)
                s.w_W[j] = (tw.angular.x, tw.angular.y, tw.angular.z)
                topic = tp.OBJECT_CONTACT_WRENCHES
                cw = de(parts[topic], ty[topic])
                if list(cw.frame_id) != frames:
                    raise DerivedError(f"grasp frames {list(cw.frame_id)}, expected {frames}")
                s.F_e[j] = [_wrench_row(w) for w in cw.wrench]
                topic = tp.POSITION_STATE
                ps = de(parts[topic], ty[topic])
                s.p_d_W[j] = _sized(ps.reference, 6, "reference")[:3]
                rv_d[j] = ps.reference[3:6]
                s.v_cmd[j] = _sized(ps.output, 6, "output")
                s.theta_hat[j] = _sized(ps.estimate, 7, "estimate")
                s.wrench_cmd[j] = _sized(ps.wrench, 6, "wrench")
                for i, (topic_c, topic_f) in enumerate(zip(contribs, commands, strict=True)):
                    topic = topic_c
                    c = de(parts[topic], ty[topic])
                    s.contrib_inertia[j, i] = np.reshape(c.apparent_inertia, (6, 6))
                    s.contrib_bias[j, i] = c.bias_wrench
                    s.leg_length[j, i] = c.leg_length
                    s.leg_velocity[j, i] = c.leg_velocity
                    s.leg_force[j, i] = c.leg_force
                    s.cond_H[j, i] = c.cond_h
                    topic = topic_f
                    f = de(parts[topic], ty[topic])
                    command[j, i] = _sized(f.force, 6, "force")
                    if len(f.saturated):
                        s.saturated[j, i] = _sized(f.saturated, 6, "saturated")
            except (DerivedError, ValueError) as exc:
                raise DerivedError(f"{topic} step {k}: {exc}") from exc
        return self._finish(s, rv_d), command

    def _finish(self, s: RunSeries, rv_d: F64) -> RunSeries:
        """``s`` with what follows from the decoded values: ``q_d_WO`` from the reference's
        rotation vectors ``rv_d``, ``F_int`` = P F_e at the true grasps."""
        m, n = s.n_steps, s.n_platforms
        s.q_d_WO[:] = Rotation.from_rotvec(rv_d).as_quat()
        R_WO = Rotation.from_quat(s.q_WO).as_matrix().reshape(m, 3, 3)
        for j in range(m):
            s.F_int[j] = internal_wrench(
                self._grasped, R_WO[j], s.F_e[j].reshape(-1), self._length_scale_m
            ).reshape(n, 6)
        return s


def _wrench_row(w: Any) -> tuple[float, ...]:
    f, t = w.force, w.torque
    return (f.x, f.y, f.z, t.x, t.y, t.z)


def _sized(values: Any, size: int, what: str) -> Any:
    if len(values) != size:
        raise DerivedError(f"{what} has {len(values)} entries, expected {size}")
    return values
