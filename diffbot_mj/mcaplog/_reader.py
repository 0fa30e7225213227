"""Read a run's MCAP file back as a client would (the ``mcap`` reader and the schemas in the file only)."""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory

from . import _records as records


__all__ = ["FOXGLOVE_TOPICS", "REQUIRED_METADATA", "RunData", "read_run", "CheckError", "check_file"]


#: The Foxglove schema each Foxglove topic must have.
FOXGLOVE_TOPICS = {records.TF_TOPIC: "foxglove.FrameTransforms", records.SCENE_TOPIC: "foxglove.SceneUpdate",
                   records.TRACE_TOPIC: "foxglove.SceneUpdate", records.TRACE_TAIL_TOPIC: "foxglove.SceneUpdate",
                   records.LOG_TOPIC: "foxglove.Log"}
REQUIRED_METADATA = (records.META_RUN, records.META_PARAMS, records.META_VERSIONS, records.RUN_END)


@dataclass
class RunData:
    """A decoded run log.

    Attributes:
        metadata: ``{name: {key: value}}`` under the ``diffbot.*`` names (:class:`records.MetadataView`:
            a log written under the old ``diffbot-mj/...`` names reads the same).
        attachments: ``{name: bytes}``.
        channels: ``{topic: schema name}`` of every channel (with or without messages).
        counts: messages per topic, as read.
        numeric: ``{path: {"t": (n,) s, column: (n,) ...}}`` of the ``diffbot_mj.*`` channels, one entry
            per group keyed by its Foxglove message path, e.g. ``run.numeric["/mujoco/state.current_A"]["i_L"]``
            (``records.message_path``); a flat message (no groups) is keyed by its topic.
        transforms: the last transform of every child frame: ``{child: (parent, (x, y, z), (qx, qy, qz, qw))}``.
        scene: the decoded SceneUpdate messages ``[(topic, log_time_ns, message)]`` if asked for.
        logs: the ``/log`` messages ``[(log_time_ns, level name, name, message)]``.
        log_stamps: each ``/log`` message's own timestamp [ns] (the time a finding first happened;
            the log time of a finding of a streamed run is the run's end), in the order of ``logs``.
        run_end: the ``diffbot.run_end`` record: ``status``, ``reason``, ``t_end_s`` (and,
            for a recovered file, ``chunks_kept``, ``chunks_lost``, ``original_status``, ...);
            {} if the file has none.
    """

    metadata: dict[str, dict[str, str]] = field(default_factory=records.MetadataView)
    attachments: dict[str, bytes] = field(default_factory=dict)
    channels: dict[str, str] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    numeric: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    transforms: dict[str, tuple] = field(default_factory=dict)
    scene: list = field(default_factory=list)
    logs: list = field(default_factory=list)
    log_stamps: list = field(default_factory=list)
    run_end: dict[str, str] = field(default_factory=dict)

    @staticmethod
    def state_path(robot: str, group: str) -> str:
        """The key in :attr:`numeric` of one numeric group of a robot's state: ``/<robot>/state.<group>``."""
        return records.message_path(records.state_topic(robot), group)

    @property
    def run_record(self) -> dict[str, str]:
        """The ``diffbot.run`` metadata record (scenario, integrator, dt, ...); {} if the file has none."""
        return dict(self.metadata.get(records.META_RUN, {}))

    @property
    def params_record(self) -> dict[str, str] | None:
        """The ``diffbot.params`` metadata record (the parameters in SI units, as text), or None."""
        got = self.metadata.get(records.META_PARAMS)
        return None if got is None else dict(got)


def read_run(path, *, topics=None, keep_scene: bool = False) -> RunData:
    """Decode every message (or those of ``topics``) with the schemas embedded in the file.

    Args:
        path: the .mcap file.
        topics: the topics to decode; None: every topic (metadata and attachments are read in any case).
        keep_scene: keep the decoded ``foxglove.SceneUpdate`` messages in :attr:`RunData.scene`.

    Returns:
        The decoded run (:class:`RunData`), its numeric channels as ``(n,)`` arrays per field.
    """
    out = RunData()
    cols: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for m in reader.iter_metadata():
            out.metadata[m.name] = dict(m.metadata)
        for a in reader.iter_attachments():
            out.attachments[a.name] = bytes(a.data)
        summary = reader.get_summary()
        if summary is not None:  # every channel, also those without a message (e.g. an empty /log)
            for ch in summary.channels.values():
                sc = summary.schemas.get(ch.schema_id)
                out.channels[ch.topic] = sc.name if sc is not None else ""
        counts: Counter = Counter()
        for schema, channel, message, decoded in reader.iter_decoded_messages(topics=topics, log_time_order=True):
            topic = channel.topic
            out.channels[topic] = schema.name
            counts[topic] += 1
            if schema.name.startswith("diffbot_mj."):
                t = message.log_time * 1e-9
                flat = None
                for fd in decoded.DESCRIPTOR.fields:
                    if fd.message_type is not None:      # a group: its own entry, /robot/state.group
                        c = cols[records.message_path(topic, fd.name)]
                        c["t"].append(t)
                        sub = getattr(decoded, fd.name)
                        for sf in fd.message_type.fields:
                            c[sf.name].append(getattr(sub, sf.name))
                    else:
                        if flat is None:
                            flat = cols[topic]
                            flat["t"].append(t)
                        flat[fd.name].append(getattr(decoded, fd.name))
            elif schema.name == "foxglove.FrameTransforms":
                for tf in decoded.transforms:
                    out.transforms[tf.child_frame_id] = (
                        tf.parent_frame_id, (tf.translation.x, tf.translation.y, tf.translation.z),
                        (tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w))
            elif schema.name == "foxglove.SceneUpdate" and keep_scene:
                out.scene.append((topic, message.log_time, decoded))
            elif schema.name == "foxglove.Log":
                out.logs.append((message.log_time, type(decoded).Level.Name(decoded.level), decoded.name,
                                 decoded.message))
                out.log_stamps.append(decoded.timestamp.ToNanoseconds())
        out.counts = dict(counts)
    out.run_end = dict(out.metadata.get(records.RUN_END, {}))
    out.numeric = {t: {k: np.asarray(v) for k, v in c.items()} for t, c in cols.items()}
    return out


class CheckError(AssertionError):
    """A run log is not what a Foxglove client expects."""


def _resolve(frame: str, parents: dict[str, str]) -> bool:
    seen = set()
    while frame != records.WORLD:
        if frame in seen or frame not in parents:
            return False
        seen.add(frame)
        frame = parents[frame]
    return True


def check_file(path) -> dict:
    """Check a finished log as a client would; raise :class:`CheckError` naming the first problem.

    Checks: the summary reads; every record in file order parses (chunk CRCs checked) and
    every message decodes with its channel's embedded schema; log times never decrease in
    file order and publish time = log time; per-channel and total message counts, chunk,
    schema, channel, metadata and attachment counts, and the time range equal the
    Statistics record; chunks are zstd; Foxglove topics have Foxglove's schema names (and are
    there, unless the file has no message at all); every
    TF child and every SceneEntity frame reaches ``world``; the run metadata is present, and
    the ``diffbot.run_end`` record has a known status, a reason and t_end_s.

    Args:
        path: the MCAP file.

    Returns:
        A summary (counts, sizes): messages, chunks, channels, schemas, metadata names, attachments, frames,
        bytes, t_end_ns, the run_end record and each topic's message count.

    Raises:
        CheckError: naming the first problem.
    """
    path = Path(path)
    factory = DecoderFactory()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders = {}
    counts: Counter = Counter()
    last_t = -1
    t_min, t_max = None, 0
    n_chunks = 0
    parents: dict[str, str] = {}
    scene_frames: set[str] = set()
    with open(path, "rb") as fh:
        for rec in StreamReader(fh, emit_chunks=True, validate_crcs=True).records:
            if isinstance(rec, Chunk):
                n_chunks += 1
                if rec.compression != "zstd":
                    raise CheckError(f"chunk {n_chunks} compression is {rec.compression!r}, not zstd")
                from mcap.stream_reader import breakup_chunk
                inner = breakup_chunk(rec, validate_crc=True)
            else:
                inner = [rec]
            for r in inner:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                elif isinstance(r, Channel):
                    channels[r.id] = r
                elif isinstance(r, Message):
                    ch = channels.get(r.channel_id)
                    if ch is None:
                        raise CheckError(f"message on unknown channel {r.channel_id}")
                    if r.log_time < last_t:
                        raise CheckError(f"log time decreases: {r.log_time} after {last_t} ({ch.topic})")
                    if r.publish_time != r.log_time:
                        raise CheckError(f"{ch.topic}: publish time {r.publish_time} != log time {r.log_time}")
                    last_t = r.log_time
                    t_min = r.log_time if t_min is None else t_min
                    t_max = max(t_max, r.log_time)
                    dec = decoders.get(ch.id)
                    if dec is None:
                        dec = decoders[ch.id] = factory.decoder_for(ch.message_encoding, schemas.get(ch.schema_id))
                        if dec is None:
                            raise CheckError(f"{ch.topic}: no decoder for encoding {ch.message_encoding!r}")
                    try:
                        msg = dec(r.data)
                    except Exception as e:  # noqa: BLE001 - any decode failure is the finding
                        raise CheckError(f"{ch.topic} @ {r.log_time}: does not decode: {e}") from e
                    counts[ch.id] += 1
                    name = schemas[ch.schema_id].name
                    if name == "foxglove.FrameTransforms":
                        for tf in msg.transforms:
                            parents[tf.child_frame_id] = tf.parent_frame_id
                    elif name == "foxglove.SceneUpdate":
                        scene_frames.update(e.frame_id for e in msg.entities)
        fh.seek(0)
        reader = make_reader(fh)
        summary = reader.get_summary()
        metadata = records.MetadataView({m.name: m.metadata for m in reader.iter_metadata()})
        attachments = [a.name for a in reader.iter_attachments()]
    if summary is None or summary.statistics is None:
        raise CheckError("no summary / statistics")
    st = summary.statistics
    if dict(st.channel_message_counts) != {k: v for k, v in counts.items()}:
        raise CheckError(f"per-channel counts {dict(counts)} != statistics {dict(st.channel_message_counts)}")
    total = sum(counts.values())
    checks = [("message_count", st.message_count, total), ("chunk_count", st.chunk_count, n_chunks),
              ("schema_count", st.schema_count, len(schemas)), ("channel_count", st.channel_count, len(channels)),
              ("metadata_count", st.metadata_count, len(metadata)),
              ("attachment_count", st.attachment_count, len(attachments)),
              ("message_start_time", st.message_start_time, t_min or 0), ("message_end_time", st.message_end_time,
                                                                          t_max)]
    for what, stat, seen in checks:
        if stat != seen:
            raise CheckError(f"statistics {what} = {stat}, read {seen}")
    by_topic = {c.topic: schemas[c.schema_id].name for c in channels.values()}
    for topic, want in FOXGLOVE_TOPICS.items():
        # a file with no message (cut before its first chunk, recovered) has no channels at all
        if by_topic.get(topic) != want and (total or topic in by_topic):
            raise CheckError(f"{topic}: schema {by_topic.get(topic)!r}, want {want!r}")
    for topic, name in by_topic.items():
        if not (name.startswith("foxglove.") or name.startswith("diffbot_mj.")):
            raise CheckError(f"{topic}: unexpected schema {name!r}")
    bad = sorted(f for f in parents if not _resolve(f, parents))
    if bad:
        raise CheckError(f"TF frames not reaching {records.WORLD!r}: {bad}")
    bad = sorted(f for f in scene_frames if f != records.WORLD and not _resolve(f, parents))
    if bad:
        raise CheckError(f"scene entity frames not reaching {records.WORLD!r}: {bad}")
    for name in REQUIRED_METADATA:
        if name not in metadata:
            raise CheckError(f"metadata {name!r} missing")
    end = metadata[records.RUN_END]
    if end.get("status") not in records.RUN_END_STATUSES + (records.RECOVERED,) or not {"reason", "t_end_s"} <= end.keys():
        raise CheckError(f"{records.RUN_END} {dict(end)}: want status in {records.RUN_END_STATUSES + (records.RECOVERED,)}, "
                         "reason and t_end_s")
    return {"messages": total, "chunks": n_chunks, "channels": len(channels), "schemas": len(schemas),
            "metadata": sorted(metadata), "attachments": attachments, "frames": sorted(parents),
            "bytes": path.stat().st_size, "t_end_ns": t_max, "run_end": dict(end),
            "topics": {channels[c].topic: n for c, n in sorted(counts.items())}}
