"""MCAP run logs: content, as a Python client reads it back.

Data (tests/test_mcap_demo.py): analytic paper and rigid runs of fig10, and a "mujoco" that is
rigid slightly perturbed, with contact-load and friction-demand extras: known values to read back
(real MuJoCo runs are logged in tests/test_runlog.py, test_live.py and the run-all tests).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from google.protobuf import descriptor_pb2
from mcap.reader import make_reader
from mcap.records import Metadata
from mcap.stream_reader import StreamReader

from analytic.trajectory import Trajectory
from diffbot_mj.mcaplog._records import (ERROR_GROUPS, GROUPS, RUN_END, SCENE_TOPIC, TF_TOPIC, TRACE_TAIL_TOPIC,
                                         TRACE_TOPIC)
from diffbot_mj.mcaplog import Rates, RunLogger, read_run, write_run
from diffbot_mj.mcaplog._reader import check_file
from test_mcap_demo import demo_trajectories, write_broken_tf_file, write_demo
from diffbot_mj.mcaplog._reader import CheckError

T_END = 3.0  # s of fig10: the first pulses of both inputs
MJCF = "<mujoco model='diffbot'><worldbody/></mujoco>"


@pytest.fixture(scope="module")
def demo():
    return demo_trajectories("fig10", t_end=T_END)


@pytest.fixture(scope="module")
def logged(demo, tmp_path_factory):
    trajs, p = demo
    path = tmp_path_factory.mktemp("mcap") / "fig10.mcap"
    write_demo(path, trajs, p, mjcf_xml=MJCF, meta={"created_utc": "fixed"})
    return path, read_run(path, keep_scene=True), trajs, p


def _plot_rows(t, hz):
    t_ns = np.rint(t * 1e9).astype(np.int64)
    tick = t_ns // int(round(1e9 / hz))
    return np.concatenate([[True], tick[1:] != tick[:-1]])


def test_the_file_passes_the_client_checks(logged):
    path, run, trajs, _ = logged
    summary = check_file(path)
    assert summary["messages"] == sum(run.counts.values())
    assert summary["attachments"] == ["model.xml"]
    assert set(summary["frames"]) == {f"{r}/{link}" for r in ("mujoco", "paper", "rigid")
                                      for link in ("base_link", "left_wheel", "right_wheel")}


def test_schema_names_are_foxglove_and_numeric_topics_carry_units(logged):
    _, run, _, _ = logged
    assert run.channels[TF_TOPIC] == "foxglove.FrameTransforms"
    for topic in (SCENE_TOPIC, TRACE_TOPIC, TRACE_TAIL_TOPIC):
        assert run.channels[topic] == "foxglove.SceneUpdate"
    # one numeric topic per robot and one per compared robot, one message per sample
    numeric = {t: s for t, s in run.channels.items() if s.startswith("diffbot_mj.")}
    assert numeric == {"/mujoco/state": "diffbot_mj.state_mujoco", "/paper/state": "diffbot_mj.state_paper",
                       "/rigid/state": "diffbot_mj.state_rigid",
                       "/error/mujoco_minus_paper": "diffbot_mj.error_mujoco_minus_paper",
                       "/error/mujoco_minus_rigid": "diffbot_mj.error_mujoco_minus_rigid"}
    assert len({run.counts[t] for t in numeric}) == 1
    # every group's message path ends with the unit of its fields
    units = ("_A", "_rad_s", "_m_s", "_Nm", "_rad", "_m", "_N", "_duty", "friction_demand", "_count", "_W")
    for path in run.numeric:
        assert path.split(".")[0] in numeric and path.endswith(units), path
    assert run.numeric["/mujoco/state.current_A"].keys() == {"t", "i_L", "i_P"}
    assert run.numeric["/mujoco/state.contact_normal_N"].keys() == {"t", "N_L", "N_P", "N_K"}
    assert run.numeric["/mujoco/state.slip_m_s"].keys() == {"t", "slip_L", "slip_P", "slip_K"}
    assert run.numeric["/mujoco/state.friction_demand"].keys() == {"t", "fd_L", "fd_P"}
    assert "/paper/state.contact_normal_N" not in run.numeric  # analytic models have no contacts


def test_numeric_values_are_the_trajectory_values_bit_for_bit(logged):
    _, run, trajs, _ = logged
    for robot, tr in trajs.items():
        sel = _plot_rows(tr.t, Rates().plot_hz)
        groups = dict(GROUPS)
        for suffix, cols in groups.items():
            topic = f"/{robot}/state.{suffix}"
            present = [c for c in cols if c in tr.columns]
            if not present:
                assert topic not in run.numeric
                continue
            got = run.numeric[topic]
            np.testing.assert_array_equal(got["t"], np.rint(tr.t[sel] * 1e9) * 1e-9)
            single = robot != "mujoco"      # the robots compared with the reference: float32
            for c in present:
                want = tr[c][sel].astype(np.float32) if single else tr[c][sel]
                np.testing.assert_array_equal(got[c], want, err_msg=f"{topic}.{c}")


def test_errors_are_mujoco_minus_each_analytic_model(logged):
    _, run, trajs, _ = logged
    mj = trajs["mujoco"]
    sel = _plot_rows(mj.t, Rates().plot_hz)
    for other in ("paper", "rigid"):
        for suffix in ERROR_GROUPS:
            topic = f"/error/mujoco_minus_{other}.{suffix}"
            got = run.numeric[topic]
            for c in GROUPS[suffix]:
                if c not in mj.columns:
                    continue
                want = mj[c][sel] - trajs[other][c][sel]
                if c == "alpha":
                    want = (want + math.pi) % (2 * math.pi) - math.pi
                # float32 of the error computed in double (7 digits of the error itself)
                np.testing.assert_allclose(got[c], want.astype(np.float32), rtol=1e-7, atol=1e-37, err_msg=topic)
    assert not any(t.startswith("/error/mujoco_minus_paper.input") for t in run.numeric)


def test_metadata_and_attachment_are_there(logged):
    _, run, _, p = logged
    assert run.metadata["diffbot.run"]["scenario"] == "fig10"
    assert run.metadata["diffbot.run"]["dt_s"] == "0.001"
    assert run.metadata["diffbot.run"]["reference"] == "mujoco"
    assert {k: float(v) for k, v in run.metadata["diffbot.params"].items()} == p.as_dict()
    assert run.metadata["diffbot.param_units"]["R"] == "ohm"
    assert {"diffbot-mj", "mujoco", "git_commit"} <= run.metadata["diffbot.versions"].keys()
    assert run.metadata["diffbot.robot.mujoco"]["drawn"] == "solid"
    assert run.metadata["diffbot.robot.paper"]["drawn"] == "ghost"
    assert run.attachments["model.xml"] == MJCF.encode()


def test_metadata_and_attachment_come_before_the_first_message(logged):
    """So that a file cut anywhere after its first chunk keeps them (see test_mcap_recover)."""
    path = logged[0]
    kinds = []
    with open(path, "rb") as fh:
        for rec in StreamReader(fh, emit_chunks=True).records:
            kinds.append(type(rec).__name__ if not isinstance(rec, Metadata) or rec.name != RUN_END else "RunEnd")
    first_chunk = kinds.index("Chunk")
    assert kinds[:first_chunk].count("Metadata") == 7
    assert "Attachment" in kinds[:first_chunk]
    data_end = kinds.index("DataEnd")
    assert "Metadata" not in kinds[first_chunk:data_end]
    # how the file ended comes after the last chunk and its indexes, right before DataEnd
    assert kinds[data_end - 1] == "RunEnd" and kinds.count("RunEnd") == 1


def test_versions_are_collected_by_default(tmp_path, demo):
    trajs, p = demo
    short = {k: Trajectory(v.data[:5], v.columns) for k, v in trajs.items()}
    path = write_run(tmp_path / "v.mcap", short, p, {"scenario": "fig10"})
    v = read_run(path).metadata["diffbot.versions"]
    assert v["diffbot-mj"] == "0.1.0" and v["mujoco"] != "" and v["git_commit"] != ""


def test_transforms_follow_the_pose_and_the_wheel_angle(logged):
    _, run, trajs, p = logged
    for robot, tr in trajs.items():
        parent, xyz, q = run.transforms[f"{robot}/base_link"]
        assert parent == "world"
        assert xyz == pytest.approx((tr["x_B"][-1], tr["y_B"][-1], 0.0), abs=1e-15)
        a = tr["alpha"][-1]
        assert q == pytest.approx((0, 0, math.sin(a / 2), math.cos(a / 2)), abs=1e-15)
        for side, col, y in (("left_wheel", "omega_L", p.l_L), ("right_wheel", "omega_P", -p.l_P)):
            parent, xyz, q = run.transforms[f"{robot}/{side}"]
            assert parent == f"{robot}/base_link"
            assert xyz == pytest.approx((0.0, y, p.r))
            phi = np.trapezoid(tr[col] / p.p_G, tr.t)
            assert q == pytest.approx((0, math.sin(phi / 2), 0, math.cos(phi / 2)), abs=1e-9)


def test_tf_rate_and_last_sample(logged):
    _, run, trajs, _ = logged
    t = trajs["mujoco"].t
    assert run.counts[TF_TOPIC] == _plot_rows(t, Rates().tf_hz).sum()  # 100 Hz, t = 3 s is a tick itself


def test_static_geometry_is_published_once_solid_and_ghosts(logged):
    _, run, _, _ = logged
    scene = [(t, m) for topic, t, m in run.scene if topic == SCENE_TOPIC]
    assert len(scene) == 1 and scene[0][0] == 0
    ents = {e.id: e for e in scene[0][1].entities}
    assert set(ents) == {f"{r}/{part}" for r in ("mujoco", "paper", "rigid")
                         for part in ("chassis", "left_wheel", "right_wheel")}
    for e in ents.values():
        assert e.frame_locked and e.frame_id == e.id.replace("chassis", "base_link")
        assert e.lifetime.seconds == 0 and e.lifetime.nanos == 0  # forever
    assert ents["mujoco/chassis"].cubes[0].color.a == 1.0
    assert ents["paper/chassis"].cubes[0].color.a < 0.5
    assert len(ents["mujoco/chassis"].spheres) == 2  # caster and CoG marker


def test_traces_complete_plus_tail_cover_the_run(logged):
    _, run, trajs, _ = logged
    full = [(t, m) for topic, t, m in run.scene if topic == TRACE_TOPIC]
    tail = [(t, m) for topic, t, m in run.scene if topic == TRACE_TAIL_TOPIC]
    assert Rates().trace_full_period_s == 10.0
    assert [t for t, _ in full] == [0, 3_000_000_000]  # at the start, every 10 s, and the end
    assert len(tail) == 32  # 10 Hz over 3 s, both ends included, and the reset after the final complete trace
    assert tail[-1][0] == 3_000_000_000 and len(tail[-1][1].entities[0].lines[0].points) == 1
    last = {e.id: e for e in full[-1][1].entities}
    for robot, tr in trajs.items():
        ent = last[f"{robot}/trace"]
        assert ent.frame_id == "world" and len(ent.lines) == 4  # L, P, K, T
        pts = ent.lines[0].points  # L
        assert len(pts) == 31
        assert (pts[-1].x, pts[-1].y) == (tr["x_L"][-1], tr["y_L"][-1])
        assert (pts[10].x, pts[10].y) == (tr["x_L"][1000], tr["y_L"][1000])  # t = 1 s
        T = ent.lines[3].points
        assert (T[-1].x, T[-1].y) == (tr["x_T"][-1], tr["y_T"][-1])
    # after a seek Foxglove shows the last message of each topic: the last complete trace
    # (t <= 2 s) and the last tail (2 s .. now) together hold every sample
    at = 2_500_000_000
    f = [m for t, m in full if t <= at][-1]
    tl = [m for t, m in tail if t <= at][-1]
    n_full = len(f.entities[0].lines[0].points)
    n_tail = len(tl.entities[0].lines[0].points)
    assert n_full + n_tail - 1 == 26  # samples at 0.0, 0.1, ..., 2.5 s (the tail starts at the full's end)


def test_streaming_step_by_step_gives_the_same_messages_as_whole_trajectories(tmp_path, demo):
    trajs, p = demo
    short = {k: Trajectory(v.data[:700], v.columns) for k, v in trajs.items()}
    a = write_demo(tmp_path / "batch.mcap", short, p, meta={"created_utc": "x"})
    b = tmp_path / "stream.mcap"
    with RunLogger(b, params=p, scenario="fig10", integrator="analytic (stand-in)", dt=1e-3,
                   versions={"diffbot-mj": "test", "mujoco": "none (stand-in)", "git_commit": "test"},
                   meta={"created_utc": "x"}) as log:
        log.add_robot("mujoco", solid=True)
        log.add_robot("paper")
        log.add_robot("rigid")
        for k in range(700):
            log.step(short["mujoco"].t[k], {n: dict(zip(tr.columns, tr.data[k])) for n, tr in short.items()})

    def messages(path):
        with open(path, "rb") as fh:
            r = make_reader(fh)
            return [(c.topic, m.log_time, m.data) for _, c, m in r.iter_messages(log_time_order=False)]

    assert messages(a) == messages(b)
    check_file(b)


def test_explicit_errors_override_the_computed_ones(tmp_path, demo):
    trajs, p = demo
    path = tmp_path / "e.mcap"
    with RunLogger(path, params=p, versions={}, rates=Rates(plot_hz=None)) as log:
        for n in ("mujoco", "paper"):
            log.add_robot(n, solid=n == "mujoco")
        for k in range(3):
            rows = {n: dict(zip(trajs[n].columns, trajs[n].data[k])) for n in ("mujoco", "paper")}
            log.step(trajs["mujoco"].t[k], rows, errors={"paper": {"i_L": 42.0}} if k == 1 else None)
    got = read_run(path).numeric["/error/mujoco_minus_paper.current_A"]
    assert got["i_L"][1] == 42.0
    assert got["i_L"][2] == np.float32(trajs["mujoco"]["i_L"][2] - trajs["paper"]["i_L"][2])  # errors: float32


def test_every_sample_when_plot_hz_is_none(tmp_path, demo):
    trajs, p = demo
    short = {k: Trajectory(v.data[:50], v.columns) for k, v in trajs.items()}
    path = write_run(tmp_path / "all.mcap", short, p, {"scenario": "fig10"}, rates=Rates(plot_hz=None, tf_hz=None))
    run = read_run(path)
    assert run.counts["/paper/state"] == 50 and run.counts[TF_TOPIC] == 50
    np.testing.assert_array_equal(run.numeric["/paper/state.current_A"]["i_P"], short["paper"]["i_P"].astype(np.float32))


@pytest.mark.parametrize("stride", [2, 3])
def test_at_a_dt_that_does_not_divide_the_plot_period_the_messages_are_evenly_spaced(tmp_path, demo, stride):
    """dt = 2 ms (and 3 ms) against the 5 ms plot period: every plot and /tf message a whole number of samples
    after the one before (2 ms: the plot channel 6 and 4 ms apart in turn before, so that identify refused the
    log as not uniform), the rate the file records the one it has."""
    trajs, p = demo
    dt = float(np.diff(trajs["paper"].t[:2])[0]) * stride
    coarse = {k: Trajectory(v.data[::stride], v.columns) for k, v in trajs.items()}
    path = write_run(tmp_path / "c.mcap", coarse, p, {"scenario": "fig10", "dt": dt})
    run = read_run(path)
    want = {"plot": math.floor(1 / (Rates().plot_hz * dt) + 1e-9), "tf": math.floor(1 / (Rates().tf_hz * dt) + 1e-9)}
    t = run.numeric["/paper/state.current_A"]["t"]
    assert np.allclose(np.diff(t), max(1, want["plot"]) * dt, rtol=0, atol=1e-9), np.unique(np.round(np.diff(t), 6))
    with open(path, "rb") as fh:
        tf_t = np.array([m.log_time for _, ch, m in make_reader(fh).iter_messages(topics=[TF_TOPIC])]) * 1e-9
    gaps = np.unique(np.round(np.diff(np.unique(tf_t)[:-1]), 9))     # the last sample has /tf whenever it falls
    assert np.allclose(gaps, want["tf"] * dt, rtol=0, atol=1e-9), gaps
    rates = {m.name: m.metadata for m in _metadata(path)}["diffbot.run"]
    assert float(rates["rates.plot_hz"]) == pytest.approx(1 / (max(1, want["plot"]) * dt), rel=1e-12)


def _metadata(path):
    with open(path, "rb") as fh:
        return list(make_reader(fh).iter_metadata())


def test_analytic_only_run_has_no_error_channels(tmp_path, demo):
    trajs, p = demo
    short = {k: Trajectory(v.data[:20], v.columns) for k, v in trajs.items() if k != "mujoco"}
    path = write_run(tmp_path / "an.mcap", short, p, {"scenario": "fig10"})
    run = read_run(path)
    assert not any(t.startswith("/error/") for t in run.channels)
    assert run.metadata["diffbot.robot.paper"]["drawn"] == "solid"  # no MuJoCo: the first is drawn solid
    check_file(path)


def test_misuse_is_refused_with_a_message(tmp_path, demo):
    trajs, p = demo
    row = {n: dict(zip(tr.columns, tr.data[0])) for n, tr in trajs.items()}
    with RunLogger(tmp_path / "m.mcap", params=p, versions={}) as log:
        log.add_robot("mujoco", solid=True)
        with pytest.raises(ValueError, match="unique"):
            log.add_robot("mujoco")
        with pytest.raises(ValueError, match="undeclared"):
            log.step(0.0, row)
        log.step(0.5, {"mujoco": row["mujoco"]})
        with pytest.raises(ValueError, match="after the first step"):
            log.add_robot("paper")
        with pytest.raises(ValueError, match="backwards"):
            log.step(0.25, {"mujoco": row["mujoco"]})
    check_file(tmp_path / "m.mcap")  # still finished and valid
    with pytest.raises(ValueError, match="closed"):
        log.step(1.0, {"mujoco": row["mujoco"]})


def test_log_time_is_integer_nanoseconds_of_simulated_time(logged):
    path = logged[0]
    with open(path, "rb") as fh:
        times = sorted({m.log_time for _, c, m in make_reader(fh).iter_messages() if c.topic == "/paper/state"})
    assert times[:3] == [0, 5_000_000, 10_000_000] and times[-1] == 3_000_000_000


def test_check_file_finds_a_broken_tf_tree(tmp_path):
    with pytest.raises(CheckError, match="not reaching 'world'"):
        check_file(write_broken_tf_file(tmp_path / "bad.mcap"))


def test_extra_columns_without_a_group_go_to_extra_by_unit_and_custom_groups_work(tmp_path, demo):
    trajs, p = demo
    tr = trajs["paper"]
    n = 10
    data = {c: tr[c][:n] for c in tr.columns}
    data["P_el"] = np.full(n, 3.0)   # unit given: W
    data["mystery"] = np.full(n, 7.0)  # no unit known: "1"
    path = tmp_path / "x.mcap"
    with RunLogger(path, params=p, versions={}, units={"P_el": "W"}, rates=Rates(plot_hz=None)) as log:
        log.add_robot("paper", solid=True, groups={"wheel_loads_N": ("M_L",)})
        log.log_arrays(tr.t[:n], {"paper": data})
    run = read_run(path)
    assert run.numeric["/paper/state.extra_W"]["P_el"].tolist() == [3.0] * n
    assert run.numeric["/paper/state.extra_1"]["mystery"].tolist() == [7.0] * n
    assert run.numeric["/paper/state.wheel_loads_N"]["M_L"].tolist() == tr["M_L"][:n].tolist()
    check_file(path)


def test_rows_as_sequences_in_declared_column_order(tmp_path, demo):
    trajs, p = demo
    tr = trajs["paper"]
    a, b = tmp_path / "seq.mcap", tmp_path / "dict.mcap"
    for path, as_seq in ((a, True), (b, False)):
        with RunLogger(path, params=p, versions={}, meta={"created_utc": "x"}) as log:
            log.add_robot("paper", solid=True, columns=tr.columns)
            for k in range(300):
                log.step(tr.t[k], {"paper": tr.data[k] if as_seq else dict(zip(tr.columns, tr.data[k]))})
    assert a.read_bytes() == b.read_bytes()
    with RunLogger(tmp_path / "bad.mcap", params=p, versions={}) as log:
        log.add_robot("paper")
        with pytest.raises(ValueError, match="columns="):
            log.step(0.0, {"paper": tr.data[0]})


def test_a_diverged_run_with_nan_rows_still_gives_a_valid_file(tmp_path, demo):
    """A MuJoCo run that diverged has NaN rows at its end: logged as NaN, no pose for /tf or traces."""
    trajs, p = demo
    bad = trajs["mujoco"].data.copy()
    bad[2000:, 1:] = np.nan
    trajs = dict(trajs, mujoco=Trajectory(bad, trajs["mujoco"].columns))
    path = write_demo(tmp_path / "nan.mcap", trajs, p)
    check_file(path)
    run = read_run(path)
    assert np.isnan(run.numeric["/mujoco/state.current_A"]["i_L"][-1])
    parent, xyz, q = run.transforms["mujoco/base_link"]
    k = 1999
    assert xyz[:2] == pytest.approx((bad[k, trajs["mujoco"].columns.index("x_B")],
                                     bad[k, trajs["mujoco"].columns.index("y_B")]), abs=1e-3)


def test_run_writer_writes_the_bytes_mcap_writer_writes_for_the_same_records(tmp_path, demo):
    """RunWriter lays the file out as mcap.writer.Writer does: every record of a run log (rows in bulk, single
    messages, metadata, the attachment, chunks cut by span), fed to the Writer through its public calls in file
    order, with a Writer.flush() where a chunk ends, gives the same bytes."""
    import io

    from mcap.records import Attachment, Channel, Chunk, DataEnd, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk
    from mcap.writer import CompressionType, Writer

    trajs, p = demo
    short = {k: Trajectory(v.data[:1500], v.columns, dict(v.meta)) for k, v in trajs.items()}
    path = tmp_path / "run.mcap"
    with RunLogger(path, params=p, versions={"diffbot-mj": "x"}, meta={"created_utc": "x"},
                   handle_signals=False, chunk_span_s=0.3) as log:
        for n in short:
            log.add_robot(n, solid=n == "mujoco")
        log.log_trajectories(short)
    ours = path.read_bytes()
    out = io.BytesIO()
    w = Writer(out, chunk_size=1 << 62, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True)
    kinds = set()
    with open(path, "rb") as fh:
        for r in StreamReader(fh, emit_chunks=True, validate_crcs=True).records:
            if isinstance(r, Header):
                w.start(profile=r.profile, library=r.library)
            elif isinstance(r, Metadata):
                w.add_metadata(r.name, r.metadata)
            elif isinstance(r, Attachment):
                w.add_attachment(r.create_time, r.log_time, r.name, r.media_type, r.data)
            elif isinstance(r, Chunk):
                for c in breakup_chunk(r, validate_crc=True):
                    kinds.add(type(c).__name__)
                    if isinstance(c, Schema):
                        assert w.register_schema(c.name, c.encoding, c.data) == c.id
                    elif isinstance(c, Channel):
                        assert w.register_channel(c.topic, c.message_encoding, c.schema_id, c.metadata) == c.id
                    elif isinstance(c, Message):
                        w.add_message(c.channel_id, c.log_time, c.data, c.publish_time, c.sequence)
                w.flush()
            elif isinstance(r, DataEnd):
                break
    w.finish()
    assert kinds == {"Schema", "Channel", "Message"}
    assert len(ours) > 100_000 and out.getvalue() == ours
    check_file(path)


def test_packed_payloads_are_protobufs_own_encoding(tmp_path, demo):
    """Every field present (nonzero values): the packed bytes equal SerializeToString of the schema's class,
    for flat messages and for grouped ones (one submessage per group, as /<robot>/state)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    from diffbot_mj.mcaplog import RowPacker
    from diffbot_mj.mcaplog._records import grouped_schema, numeric_schema

    def message_class(name, fds_bytes):
        pool = descriptor_pool.DescriptorPool()
        for f in descriptor_pb2.FileDescriptorSet.FromString(fds_bytes).file:
            pool.Add(f)
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))

    fields = tuple(f"f{k}" for k in range(17))  # past 15 fields the tag is two bytes
    flat = message_class("diffbot_mj.test_many", numeric_schema("diffbot_mj.test_many", fields))
    # past 15 groups the tag is two bytes; a 17-field group is longer than 127 bytes: a two-byte length
    groups = {f"g{k}_m": tuple(f"x{j}" for j in range(1 + k % 3)) for k in range(16)}
    groups["big_A"] = fields
    nested = message_class("diffbot_mj.test_state", grouped_schema("diffbot_mj.test_state", groups))
    packer = RowPacker([(3, 2), (5, len(fields)), (7, tuple(len(v) for v in groups.values()))])
    n_grouped = sum(len(v) for v in groups.values())
    rng = np.random.default_rng(1)
    values = rng.normal(size=(4, 2 + len(fields) + n_grouped))
    assert packer.n_values == values.shape[1]
    rows = packer.pack(np.array([0, 1, 2, 10**12], dtype=np.uint64), values)
    for k in range(4):
        a, b = packer.payload_spans[1]
        payload = rows[k, a:b].tobytes()
        assert payload == flat(**dict(zip(fields, values[k, 2:2 + len(fields)]))).SerializeToString()
        a, b = packer.payload_spans[2]
        payload = rows[k, a:b].tobytes()
        v = iter(values[k, 2 + len(fields):])
        want = nested()
        for g, cs in groups.items():
            for c in cs:
                setattr(getattr(want, g), c, next(v))
        assert payload == want.SerializeToString()
        assert nested.FromString(payload) == want
    # single precision (float, wire type 5): the same for float32 values
    single = message_class("diffbot_mj.test_single", grouped_schema("diffbot_mj.test_single", groups, single=True))
    packer = RowPacker([(3, 2), (7, tuple(len(v) for v in groups.values()), "float")])
    values = rng.normal(size=(4, 2 + n_grouped))
    rows = packer.pack(np.arange(4, dtype=np.uint64), values)
    for k in range(4):
        a, b = packer.payload_spans[1]
        v = iter(values[k, 2:])
        want = single()
        for g, cs in groups.items():
            for c in cs:
                setattr(getattr(want, g), c, next(v))
        assert rows[k, a:b].tobytes() == want.SerializeToString()
        assert rows[k, slice(*packer.payload_spans[0])].tobytes() == flat_pair(
            values[k, :2])


def flat_pair(v) -> bytes:
    """Two doubles as fields 1, 2 (protobuf's encoding)."""
    import struct

    return b"\x09" + struct.pack("<d", v[0]) + b"\x11" + struct.pack("<d", v[1])


def test_the_reference_in_double_the_compared_robots_and_errors_in_float(logged, tmp_path, demo):
    """Default precision: MuJoCo's state as double (bit for bit), the analytic models and the errors as float
    (the float32 nearest each value); single_precision=False: everything double."""
    from google.protobuf.descriptor_pb2 import FieldDescriptorProto as F

    path, run, trajs, _ = logged
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    kinds = {}
    for ch in summary.channels.values():
        sc = summary.schemas[ch.schema_id]
        if sc.name.startswith("diffbot_mj."):
            fds = descriptor_pb2.FileDescriptorSet.FromString(sc.data)
            kinds[ch.topic] = {f.type for m in fds.file[0].message_type for sub in m.nested_type for f in sub.field}
    assert kinds["/mujoco/state"] == {F.TYPE_DOUBLE}
    for topic in ("/paper/state", "/rigid/state", "/error/mujoco_minus_paper", "/error/mujoco_minus_rigid"):
        assert kinds[topic] == {F.TYPE_FLOAT}, topic
    short = {k: Trajectory(v.data[:20], v.columns) for k, v in demo[0].items()}
    full = read_run(write_run(tmp_path / "d.mcap", short, demo[1], {}, rates=Rates(plot_hz=None), single_precision=False))
    np.testing.assert_array_equal(full.numeric["/paper/state.current_A"]["i_L"], short["paper"]["i_L"])


def test_run_writer_refuses_unknown_channels_and_mixed_use_by_name(tmp_path):
    """A message or rows on a channel the file has no record of, a channel used both ways, a flat float layout
    (not one of the run log's): refused before anything is written into the chunk."""
    from diffbot_mj.mcaplog import RowPacker
    from diffbot_mj.mcaplog._mcapfile import RunWriter

    w = RunWriter(tmp_path / "x.mcap")
    sid = w.add_schema("s", "protobuf", b"")
    a, b = (w.add_channel(t, "protobuf", sid) for t in ("/a", "/b"))
    with pytest.raises(ValueError, match="unknown channel id 9"):
        w.add_message(9, 0, b"")
    with pytest.raises(ValueError, match=r"unknown channel ids \[9\]"):
        w.add_rows(np.zeros(1, np.uint64), RowPacker([(9, (1,))]).pack(np.zeros(1), np.zeros((1, 1))),
                   RowPacker([(9, (1,))]))
    w.add_message(a, 0, b"x")
    with pytest.raises(ValueError, match="either rows or single messages"):
        packer = RowPacker([(a, (1,))])
        w.add_rows(np.ones(1, np.uint64), packer.pack(np.ones(1), np.zeros((1, 1))), packer)
    packer = RowPacker([(b, (2,))])
    w.add_rows(np.ones(1, np.uint64), packer.pack(np.ones(1), np.zeros((1, 2))), packer)
    with pytest.raises(ValueError, match="takes rows"):
        w.add_message(b, 2, b"y")
    with pytest.raises(ValueError, match="flat message of float fields"):
        RowPacker([(a, 2, "float")])
    w.finish()
    with open(tmp_path / "x.mcap", "rb") as fh:
        assert [m.channel_id for _, _, m in make_reader(fh).iter_messages()] == [a, b]
