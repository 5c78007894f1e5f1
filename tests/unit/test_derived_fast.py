"""Block encoding and decoding of the per-step messages (coop_tools.cdr_block) against rosbags.

The oracles are rosbags' own serializer and deserializer:

- every per-step topic the bags carry, encoded a block at once (``_Plan.serialized``, what
  BagStream and the recorder write), is byte for byte ``store.serialize_cdr`` of the message
  object the topic's builder makes, for an embedded run and for synthetic series (three
  platforms, rotated grasps, saturation flags, a window that starts inside the run);
- every number :func:`cdr_block.column` reads from a block is the value of that field in
  ``store.deserialize_cdr`` of the message;
- the recorder's people-facing messages (DerivedTopics.take) are those of the per-message path
  (rosbags decoding each message, the builders, rosbags serializing), and a block with a
  message of another layout (a longer frame id, a wrong-size array) takes that path and raises
  its DerivedError, naming topic and step.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from coop_stewart_sim.scenario import load_scenario
from coop_tools import bag, cdr_block
from coop_tools.derived import (
    BLOCK_STEPS,
    DerivedError,
    DerivedTopics,
    derived_topics,
    source_topics,
)
from coop_tools.series import RunSeries
from coop_tools.sim import simulate, true_theta_steps
from scipy.spatial.transform import Rotation

from coop_stewart_sim import build as plant_build
from coop_stewart_sim import topics as tp

from .synthetic_series import make_series

pytestmark = pytest.mark.unit

NS = 1_000_000_000
STORE = bag.make_typestore()
DURATION_S = 0.2


@functools.cache
def _embedded() -> tuple[Any, RunSeries]:
    scn = load_scenario("paper").with_overrides(duration_s=DURATION_S)
    series, _ = simulate(scn)
    assert series.n_steps == scn.steps
    return scn, series


@pytest.fixture(scope="module")
def embedded() -> tuple[Any, RunSeries]:
    return _embedded()


def _synthetic3() -> RunSeries:
    R_OG = Rotation.from_euler("ZYX", [[0.0, 0.0, 0.0], [0.5, -0.2, 0.1], [-1.0, 0.3, 0.0]])
    s = make_series(120, 3, seed=3, R_OG=R_OG.as_matrix())
    s.saturated[::7, 1, 2] = True
    s.saturated[3::5, 2, :] = True
    s.leg_force[5, 0, 0] = -0.0  # the sign of a zero survives
    return s


def _reference(plan: bag._Plan, k: int) -> Iterator[tuple[str, str, bytes]]:
    for topic, msgtype, build in plan.every:
        yield topic, msgtype, bytes(STORE.serialize_cdr(build(k), msgtype))


def _assert_plan_encodes_as_rosbags(plan: bag._Plan) -> None:
    encoded = plan.serialized(STORE)
    assert [t for t, _, _ in encoded] == [t for t, _, _ in plan.every]
    for topic, _, _ in plan.every:
        assert topic in plan.columns, f"{topic} has no columns: not block-encoded"
    for k in range(plan.rows):
        for (topic, msgtype, want), (_, _, rows) in zip(_reference(plan, k), encoded, strict=True):
            assert len(rows) == plan.rows
            assert rows[k] == want, f"{topic} ({msgtype}) row {k}"


# ----------------------------------------------------------------------------------- encode
def test_every_per_step_topic_of_an_embedded_run_encodes_as_rosbags(embedded: Any) -> None:
    scn, series = embedded
    K = series.n_steps
    plan = bag._message_plan(
        series, STORE, j0=0, j1=K, step0=0, theta_true=true_theta_steps(scn)(0, K), final=None
    )
    assert {t for t, _, _ in plan.every} == set(tp.run_topics(series.info.platforms)) - {
        tp.DIAGNOSTICS,
        tp.RUN_STATUS,
    }
    _assert_plan_encodes_as_rosbags(plan)


@pytest.mark.parametrize(("j0", "j1", "step0"), [(0, 120, 0), (37, 90, 1000), (119, 120, 5)])
def test_synthetic_windows_encode_as_rosbags(j0: int, j1: int, step0: int) -> None:
    s = _synthetic3()
    theta = np.tile(np.asarray(s.info.theta_true), (j1 - j0, 1))
    theta[:, 0] += np.arange(j1 - j0)  # a payload that changes
    plan = bag._message_plan(s, STORE, j0=j0, j1=j1, step0=step0, theta_true=theta, final=None)
    assert plan.rows == j1 - j0
    _assert_plan_encodes_as_rosbags(plan)


def test_recorder_topics_with_leg_commands_encode_as_rosbags(embedded: Any) -> None:
    scn, series = embedded
    K = series.n_steps
    rng = np.random.default_rng(1)
    command = rng.normal(size=(K, series.n_platforms, 6)) * 500.0
    topics = list(derived_topics(series.info.platforms))
    plan = bag._message_plan(
        series, STORE, j0=0, j1=K, step0=0, theta_true=true_theta_steps(scn)(0, K), final=None,
        topics=topics, leg_command=command,
    )  # fmt: skip
    assert {t for t, _, _ in plan.every} == set(topics)
    _assert_plan_encodes_as_rosbags(plan)


def test_encode_refuses_numbers_left_unset_or_of_the_wrong_size() -> None:
    T: dict[str, Any] = dict(STORE.types)
    msg: Any = T["geometry_msgs/msg/WrenchStamped"](
        T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](1, 2), "world"),
        T["geometry_msgs/msg/Wrench"](
            T["geometry_msgs/msg/Vector3"](1.0, 2.0, 3.0),
            T["geometry_msgs/msg/Vector3"](4.0, 5.0, 6.0),
        ),
    )
    data = bytes(STORE.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))
    lay = cdr_block.layout(data, "geometry_msgs/msg/WrenchStamped", STORE)
    head = {"header.stamp.sec": [1, 1], "header.stamp.nanosec": [2, 2]}
    with pytest.raises(ValueError, match=r"wrench\.torque\.x is set by none"):
        cdr_block.encode(data, lay, 2, {**head, "wrench.force": np.zeros((2, 3))})
    with pytest.raises(ValueError, match="set by two"):
        cdr_block.encode(
            data, lay, 2, {**head, "wrench": np.zeros((2, 6)), "wrench.force.x": [0.0, 0.0]}
        )
    head1 = {"header.stamp.sec": [1], "header.stamp.nanosec": [2]}
    with pytest.raises(ValueError, match="5 numbers"):
        cdr_block.encode(data, lay, 1, {**head1, "wrench": np.zeros(5)})
    with pytest.raises(KeyError):
        cdr_block.encode(data, lay, 1, {**head1, "wrench": np.zeros(6), "wrench.nothing": [0.0]})
    with pytest.raises(cdr_block.LayoutError, match="not one run"):
        lay.span("header")  # int32 and uint32: two types
    got = cdr_block.encode(data, lay, 1, {"header.stamp.sec": [1], "wrench": [np.arange(6.0)]},
                           {"header.stamp.nanosec": 2})  # fmt: skip
    want = dataclasses.replace(
        msg,
        wrench=T["geometry_msgs/msg/Wrench"](
            T["geometry_msgs/msg/Vector3"](0.0, 1.0, 2.0),
            T["geometry_msgs/msg/Vector3"](3.0, 4.0, 5.0),
        ),
    )
    assert got == [bytes(STORE.serialize_cdr(want, "geometry_msgs/msg/WrenchStamped"))]


# ----------------------------------------------------------------------------------- layout
def _all_messages(scn: Any, series: RunSeries) -> dict[str, tuple[str, list[bytes]]]:
    """Every topic's messages of the embedded run, serialised by rosbags (no block encoder)."""
    K = series.n_steps
    plan = bag._message_plan(
        series, STORE, j0=0, j1=K, step0=0, theta_true=true_theta_steps(scn)(0, K),
        final=("FINISHED", ""),
    )  # fmt: skip
    out: dict[str, tuple[str, list[bytes]]] = {}
    for k in range(K):
        for topic, msgtype, build in [*plan.before(k), *plan.every, *plan.after(k)]:
            data = bytes(STORE.serialize_cdr(build(k), msgtype))
            out.setdefault(topic, (msgtype, []))[1].append(data)
    return out


def _field(msg: Any, path: str) -> Any:
    for name in path.split("."):
        msg = msg[int(name)] if name.isdigit() else getattr(msg, name)
    return msg


def test_layout_and_columns_agree_with_rosbags_for_every_topic(embedded: Any) -> None:
    scn, series = embedded
    for topic, (msgtype, messages) in _all_messages(scn, series).items():
        lay = cdr_block.layout(messages[0], msgtype, STORE)
        assert lay.end == lay.length == len(messages[0]), topic  # rosbags writes no slack
        got = cdr_block.decode(messages, msgtype, STORE)
        if topic in (tp.DIAGNOSTICS, tp.RUN_STATUS):
            continue  # their strings change from message to message
        assert got is not None, f"{topic}: messages do not share one layout"
        lay, buf = got
        decoded = [STORE.deserialize_cdr(m, msgtype) for m in messages]
        for leaf in lay.leaves:
            column = cdr_block.column(lay, buf, leaf.path)
            want = np.array(
                [np.atleast_1d(np.asarray(_field(d, leaf.path))) for d in decoded],
                dtype=leaf.dtype,
            )
            assert column.shape == want.shape, (topic, leaf.path)
            assert column.tobytes() == want.tobytes(), (topic, leaf.path)
        for path, text in lay.strings.items():
            assert all(_field(d, path) == text for d in decoded), (topic, path)
        for path, size in lay.sizes.items():
            assert all(len(_field(d, path)) == size for d in decoded), (topic, path)


def test_decode_refuses_a_block_of_mixed_layouts(embedded: Any) -> None:
    scn, series = embedded
    msgtype, messages = _all_messages(scn, series)[tp.OBJECT_CONTACT_WRENCHES]
    assert cdr_block.decode(messages, msgtype, STORE) is not None
    assert cdr_block.decode([*messages, messages[0] + b"\0" * 4], msgtype, STORE) is None
    # same length, another string: the layout bytes differ
    other = bytearray(messages[3])
    other[other.index(b"platform1")] = ord("P")
    assert cdr_block.decode([*messages[:3], bytes(other)], msgtype, STORE) is None
    assert cdr_block.decode([messages[0][:-9]], msgtype, STORE) is None  # cut short
    assert cdr_block.decode([messages[0] + b"\0" * 4], msgtype, STORE) is None  # 4 > 3 slack
    assert cdr_block.decode([messages[0] + b"\0" * 3], msgtype, STORE) is not None
    big_endian = b"\x00\x00" + messages[0][2:]
    assert cdr_block.decode([big_endian], msgtype, STORE) is None


# ---------------------------------------------------------------------------- DerivedTopics
def _derived(scn: Any, series: RunSeries) -> DerivedTopics:
    return DerivedTopics(
        series.info, STORE, grasped=plant_build.grasped_platforms(scn),
        length_scale_m=scn.control.weighted_pinv_length_m, theta_true=true_theta_steps(scn),
    )  # fmt: skip


def _source_messages(scn: Any, series: RunSeries) -> list[list[tuple[str, bytes]]]:
    """Per step, the step-tagged messages the recorder hands over (rosbags-serialised)."""
    K = series.n_steps
    topics = source_topics(series.info.platforms)
    plan = bag._message_plan(
        series, STORE, j0=0, j1=K, step0=0, theta_true=true_theta_steps(scn)(0, K), final=None,
        topics=topics,
    )  # fmt: skip
    assert {t for t, _, _ in plan.every} == set(topics)
    return [[(t, m) for t, _, m in _reference(plan, k)] for k in range(K)]


def _old_take(d: DerivedTopics, k0: int, steps: list[dict[str, bytes]]) -> list[tuple[Any, ...]]:
    """What DerivedTopics wrote before the block path: rosbags decodes each message, the
    builders make the objects, rosbags serialises them."""
    series, command = DerivedTopics._series_each(d, k0, steps)
    m = series.n_steps
    plan = bag._message_plan(
        series, STORE, j0=0, j1=m, step0=k0, theta_true=d._theta_true(k0, k0 + m), final=None,
        topics=d.topics, leg_command=command,
    )  # fmt: skip
    t_ns = np.rint(series.t * NS).astype(np.int64).tolist()
    return [(t, s, m_) for k, s in enumerate(t_ns) for t, _, m_ in _reference(plan, k)]


def _run(
    d: DerivedTopics,
    per_step: list[list[tuple[str, bytes]]],
    *,
    with_old: bool = True,
    flush_at: frozenset[int] = frozenset(),
) -> tuple[list[tuple[Any, ...]], list[tuple[Any, ...]]]:
    """Feed every message; take() as the recorder does (every BLOCK_STEPS steps, after the
    steps of ``flush_at`` as at its flushes, and at the end); also (``with_old``) the old
    path's output of the same blocks."""
    got: list[tuple[Any, ...]] = []
    old: list[tuple[Any, ...]] = []
    for k, messages in enumerate(per_step):
        for topic, data in messages:
            d.feed(topic, data)
        if d.waiting() >= BLOCK_STEPS or k == len(per_step) - 1 or k in flush_at:
            if with_old:
                old += _old_take(d, d.steps_taken, list(d._complete))
            got += list(d.take(force=True))
    return got, old


def _spy(d: DerivedTopics) -> list[int]:
    """Counts the blocks ``d`` decodes message by message (appends their first step)."""
    calls: list[int] = []
    each = d._series_each

    def spied(k0: int, steps: list[dict[str, bytes]]) -> tuple[RunSeries, Any]:
        calls.append(k0)
        return each(k0, steps)

    d._series_each = spied  # type: ignore[method-assign]
    return calls


def test_derived_topics_are_those_of_the_per_message_path(embedded: Any) -> None:
    scn, series = embedded
    per_step = _source_messages(scn, series)
    d = _derived(scn, series)
    calls = _spy(d)
    got, old = _run(d, per_step)
    assert not calls, "a realistic block fell back to the per-message path"
    assert d.steps_taken == series.n_steps
    assert len(got) == len(old) == series.n_steps * len(d.topics)
    assert got == old  # topics, stamps, bytes


def test_blocks_of_any_size_are_those_of_the_per_message_path(embedded: Any) -> None:
    """The recorder's flushes take whatever is complete: blocks of one step, of a few, and
    the end of the run."""
    scn, series = embedded
    per_step = _source_messages(scn, series)
    d = _derived(scn, series)
    calls = _spy(d)
    got, old = _run(d, per_step, flush_at=frozenset({0, 1, 2, 5, 6, 17, 99, 130, 131, 198}))
    assert not calls
    assert d.steps_taken == series.n_steps
    assert got == old


def _replace_at(
    per_step: list[list[tuple[str, bytes]]], k: int, topic: str, change: Callable[[Any], Any]
) -> list[list[tuple[str, bytes]]]:
    msgtype = tp.run_topics(_embedded()[1].info.platforms)[topic]
    out = [list(messages) for messages in per_step]
    for j, (t, data) in enumerate(out[k]):
        if t == topic:
            msg = change(STORE.deserialize_cdr(data, msgtype))
            out[k][j] = (t, bytes(STORE.serialize_cdr(msg, msgtype)))
    return out


def test_a_message_of_another_layout_takes_the_per_message_path(embedded: Any) -> None:
    """A header frame of the same length but other letters (the layout bytes differ) and a
    longer one: the per-message path decodes that block; the output is unchanged."""
    scn, series = embedded
    per_step = _source_messages(scn, series)
    want, _ = _run(_derived(scn, series), per_step)

    def frame(name: str) -> Callable[[Any], Any]:
        return lambda m: dataclasses.replace(m, header=dataclasses.replace(m.header, frame_id=name))

    for k, name in ((7, "WORLD"), (60, "world_and_more")):
        changed = _replace_at(per_step, k, tp.OBJECT_STATE, frame(name))
        d = _derived(scn, series)
        calls = _spy(d)
        got, old = _run(d, changed)
        block = k // BLOCK_STEPS * BLOCK_STEPS
        assert calls == [block], "only the block with the changed message is decoded one by one"
        assert got == old == want


@pytest.mark.parametrize(
    ("k", "topic", "change", "message"),
    [
        (
            63,
            tp.OBJECT_CONTACT_WRENCHES,
            lambda m: dataclasses.replace(m, frame_id=["platform1/grasp_x", "platform2/grasp"]),
            "grasp frames",
        ),
        (
            8,
            tp.OBJECT_CONTACT_WRENCHES,
            lambda m: dataclasses.replace(m, frame_id=["platform2/grasp", "platform1/grasp"]),
            "grasp frames",
        ),
        (
            120,
            tp.POSITION_STATE,
            lambda m: dataclasses.replace(m, estimate=m.estimate[:6]),
            "estimate has 6 entries, expected 7",
        ),
        (
            51,
            tp.platform_topic("platform2", "command"),
            lambda m: dataclasses.replace(m, force=np.zeros(5)),
            "force has 5 entries, expected 6",
        ),
    ],
)
def test_a_bad_message_raises_the_per_message_error(
    embedded: Any, k: int, topic: str, change: Callable[[Any], Any], message: str
) -> None:
    scn, series = embedded
    per_step = _replace_at(_source_messages(scn, series), k, topic, change)
    d = _derived(scn, series)
    with pytest.raises(DerivedError, match=f"^{topic} step {k}: {message}"):
        _run(d, per_step, with_old=False)


def test_a_whole_block_of_wrong_size_raises_at_its_first_step(embedded: Any) -> None:
    """Every message of the block has the same (wrong) layout: the block path's checks send
    it to the per-message path, which names the first step."""
    scn, series = embedded
    per_step = _source_messages(scn, series)
    for k in range(BLOCK_STEPS, 2 * BLOCK_STEPS):
        per_step = _replace_at(
            per_step, k, tp.POSITION_STATE, lambda m: dataclasses.replace(m, wrench=m.wrench[:3])
        )
    with pytest.raises(DerivedError, match=f"^{tp.POSITION_STATE} step {BLOCK_STEPS}: wrench"):
        _run(_derived(scn, series), per_step, with_old=False)
