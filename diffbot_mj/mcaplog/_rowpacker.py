"""Fixed-size numeric MCAP Message records packed by numpy for many log times at once (:class:`RowPacker`): the
batch path of :meth:`diffbot_mj.mcaplog._mcapfile.RunWriter.add_rows` and of the live stream."""

from __future__ import annotations

import numpy as np
from google.protobuf import descriptor_pool, message_factory
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from mcap.data_stream import RecordBuilder
from mcap.records import Message

from ._records import grouped_schema, numeric_schema


__all__ = ["RowPacker"]


class RowPacker:
    """Packs rows of float64 values into fixed-size MCAP Message records of protobuf messages.

    A message is either flat (every field ``double``) or grouped (every field a submessage of ``double``
    fields, or ``float`` ones), every field present: its size is fixed, so a whole row of messages (one
    per channel, same log time) is a fixed byte pattern into which times and values are scattered by
    numpy, for one row or for n rows at once. The pattern is made by the libraries themselves: each
    payload by protobuf (``SerializeToString`` of the message class of the channel's schema, with every
    value set), each record around it by ``mcap.records.Message.write``; where the times and values
    sit in it is found by writing it twice with different times and values (every byte of them
    differs) and comparing.

    Args:
        channels: ``[(channel_id, layout), ...]`` in row order; ``layout`` is the number of
            ``double`` fields of a flat message, or a sequence of them, one per submessage of
            a grouped message (:func:`diffbot_mj.mcaplog._records.grouped_schema`); a third item
            ``"float"`` makes the fields ``float``. A row's values are the channels' values in that order.

    Attributes:
        channel_ids: in row order.
        msg_offsets, msg_ends: each channel's Message record in a row [byte offsets].
        payload_spans: ``(start, end)`` of each channel's protobuf payload in a row [byte offsets].
        width: bytes of a row; n_values: values of a row.
    """

    # two values whose 8 (4) bytes all differ from each other's: where a pattern written with one and
    # with the other differs is where the value sits
    _A8, _B8 = np.frombuffer(bytes(range(1, 9)), "<f8")[0], np.frombuffer(bytes(range(17, 25)), "<f8")[0]
    _A4, _B4 = np.frombuffer(bytes(range(1, 5)), "<f4")[0], np.frombuffer(bytes(range(17, 21)), "<f4")[0]

    def __init__(self, channels: list[tuple]) -> None:
        self.channel_ids = [c[0] for c in channels]
        template = bytearray()
        t_pos: list[int] = []
        v8: list[int] = []   # byte offset of each float64 value in a row
        v4: list[int] = []   # and of each float32 value
        kinds: list[bool] = []  # per value: float32?
        self.msg_offsets: list[int] = []
        self.msg_ends: list[int] = []
        self.payload_spans: list[tuple[int, int]] = []
        for ch in channels:
            cid, layout = ch[0], ch[1]
            single = len(ch) > 2 and ch[2] == "float"
            a, b = (self._A4, self._B4) if single else (self._A8, self._B8)
            fill = _payload_filler(layout, single)
            pa, pb = fill(a), fill(b)
            value_pos = _differing(pa, pb)
            width = 4 if single else 8
            if len(pa) != len(pb) or len(value_pos) % width:
                raise RuntimeError(f"channel {cid}: protobuf's encoding of layout {layout!r} is not of fixed size")
            ra, rb_ = _message_record(cid, 0, pa), _message_record(cid, (1 << 64) - 1, pa)
            head = len(ra) - len(pa)
            start = len(template)
            self.msg_offsets.append(start)
            t_pos += [start + i for i in _differing(ra, rb_)]  # log time, then publish time
            (v4 if single else v8).extend(start + head + i for i in value_pos)
            kinds += [single] * (len(value_pos) // width)
            self.payload_spans.append((start + head, start + len(ra)))
            template += ra
            self.msg_ends.append(len(template))
        if len(t_pos) != 16 * len(channels):
            raise RuntimeError("mcap's Message record does not hold two 8-byte times")
        self.width = len(template)
        self.n_values = len(kinds)
        k = np.asarray(kinds, dtype=bool)
        self._i8 = np.flatnonzero(~k)     # value columns packed as float64, as float32
        self._i4 = np.flatnonzero(k) if k.any() else None
        self._template = np.frombuffer(bytes(template), dtype=np.uint8)
        self._t_pos = np.asarray(t_pos, dtype=np.intp)
        self._v8 = np.asarray(v8, dtype=np.intp)
        self._v4 = np.asarray(v4, dtype=np.intp)
        self._n_msgs = len(channels)

    def pack(self, t_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
        """``t_ns`` (n,) uint64 [ns], ``values`` (n, n_values) float64 -> (n, width) uint8 records."""
        t = np.ascontiguousarray(t_ns, dtype="<u8").reshape(-1)
        v = np.ascontiguousarray(values, dtype="<f8").reshape(len(t), self.n_values)
        rows = np.repeat(self._template[None, :], len(t), axis=0)
        tb = np.repeat(t.view(np.uint8).reshape(-1, 1, 8), 2 * self._n_msgs, axis=1).reshape(len(t), -1)
        rows[:, self._t_pos] = tb
        if self._i4 is None:
            rows[:, self._v8] = v.view(np.uint8).reshape(len(t), -1)
        else:
            rows[:, self._v8] = np.ascontiguousarray(v[:, self._i8]).view(np.uint8).reshape(len(t), -1)
            rows[:, self._v4] = np.ascontiguousarray(v[:, self._i4], dtype="<f4").view(np.uint8).reshape(len(t), -1)
        return rows


def _differing(a: bytes, b: bytes) -> list[int]:
    return [i for i, (x, y) in enumerate(zip(a, b)) if x != y]


def _message_record(channel_id: int, t: int, data: bytes) -> bytes:
    rb = RecordBuilder()
    Message(channel_id=channel_id, log_time=t, data=data, publish_time=t, sequence=0).write(rb)
    return rb.end()


def _payload_filler(layout, single: bool):
    """``fill(x)``: the protobuf payload of a message of ``layout`` with every value ``x`` (its schema built by
    :mod:`.records`, as the run log's channels are; field numbers decide the encoding, names do not)."""
    if isinstance(layout, (int, np.integer)):
        fields = tuple(f"f{j}" for j in range(1, int(layout) + 1))
        cls = _message_class("diffbot_mj.row_flat", numeric_schema("diffbot_mj.row_flat", fields))

        def fill(x):
            return cls(**{f: float(x) for f in fields}).SerializeToString()
        if single:
            raise ValueError("a flat message of float fields is not a layout of the run log")
        return fill
    groups = {f"g{g}": tuple(f"f{j}" for j in range(1, int(nf) + 1)) for g, nf in enumerate(layout, start=1)}
    name = "diffbot_mj.row_" + ("float" if single else "double")
    cls = _message_class(name, grouped_schema(name, groups, single))

    def fill(x):
        m = cls()
        for g, fs in groups.items():
            sub = getattr(m, g)
            for f in fs:
                setattr(sub, f, float(x))
        return m.SerializeToString()
    return fill


def _message_class(name: str, fds: bytes):
    pool = descriptor_pool.DescriptorPool()
    for f in FileDescriptorSet.FromString(fds).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
