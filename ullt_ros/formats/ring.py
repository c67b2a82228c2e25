"""A single-producer single-consumer byte ring in shared memory, between two processes.

The memory is an anonymous ``memfd`` (Linux; an unlinked temporary file elsewhere) that the
consumer process inherits as a file descriptor, so nothing is left behind whatever kills
either side. Records are variable-length, 8-byte aligned::

    u32 length (header + payload)  u8 kind  u8 flags  u16 topic  i64 time_ns  payload ...

The payload is the caller's; ``formats.outputs`` sends kind 1 (one message), 2 (a topic
declaration, JSON), 3 (close, empty) and 4 (a batch of messages of one size, ``time_ns`` the
first one's)::

    u32 count  u32 size  count x i64 time_ns  count x size bytes (the messages, back to back)

``put`` copies the payload from one buffer, ``put_parts`` from several (``fits`` tells whether
a series of records would all be taken). A record that would cross the end of the buffer is
preceded by a wrap marker (length 0) and starts again at offset 0. The producer never blocks:
``put`` copies the record in, or returns False when the ring has no room. Positions are
absolute byte counts (the offset is ``position % capacity``).

Publication: the producer's ``head`` reaches the consumer through a pipe (``Ring.commit``
writes it, 8 bytes), which also wakes the consumer; the kernel's pipe locking orders the
record bytes before the head. The consumer hands space back by storing its ``tail`` in the
first 8 bytes of the mapping after it has copied records out; the producer reads it only when
its cached value shows the ring full (a stale tail only under-reports the free space).
"""
from __future__ import annotations

import mmap
import os
import struct
import tempfile
from dataclasses import dataclass

import numpy as np

__all__ = ["Ring", "Record", "HEADER", "create_memory"]

HEADER = struct.Struct("<IBBHq")          # length, kind, flags, topic, time_ns
_LEN = struct.Struct("<I")
_POS = struct.Struct("<Q")
_CONTROL = 64                             # bytes before the data: tail (u64), then unused


def create_memory(size: int) -> int:
    """A file descriptor of ``size`` bytes of shared memory, inheritable by a child."""
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("ullt_outputs", 0)               # not close-on-exec
    else:                                                      # pragma: no cover - non-Linux
        shm = "/dev/shm" if os.path.isdir("/dev/shm") else None
        f = tempfile.TemporaryFile(dir=shm)
        fd = os.dup(f.fileno())
        f.close()
    os.ftruncate(fd, size)
    os.set_inheritable(fd, True)
    return fd


@dataclass(frozen=True)
class Record:
    kind: int
    flags: int
    topic: int
    time_ns: int
    data: bytes


class Ring:
    """One side of the ring over the shared memory ``fd`` (``_CONTROL`` + ``capacity`` bytes;
    capacity a multiple of 8)."""

    def __init__(self, fd: int, capacity: int):
        if capacity % 8 or capacity < 4096:
            raise ValueError("ring capacity must be a multiple of 8, at least 4096")
        self.capacity = capacity
        self._mm = mmap.mmap(fd, _CONTROL + capacity)
        self._tail = np.ndarray((1,), dtype=np.uint64, buffer=self._mm, offset=0)
        self._buf = memoryview(self._mm)[_CONTROL:]
        self.head = 0                     # producer: next write position
        self._tail_seen = 0               # producer: the consumer's tail, as last read
        self.tail = 0                     # consumer: next read position

    @staticmethod
    def size(capacity: int) -> int:
        """Bytes of shared memory a ring of ``capacity`` needs."""
        return _CONTROL + capacity

    # -- producer ---------------------------------------------------------------------------
    def put(self, kind: int, flags: int, topic: int, time_ns: int, data) -> bool:
        """Copy one record in; False (nothing written) if the ring has no room for it."""
        n = HEADER.size + len(data)
        r = self._reserve(n)
        if r is None:
            return False
        off, head = r
        HEADER.pack_into(self._buf, off, n, kind, flags, topic, time_ns)
        self._buf[off + HEADER.size:off + n] = data
        self.head = head + ((n + 7) & ~7)
        return True

    def put_parts(self, kind: int, flags: int, topic: int, time_ns: int, parts) -> bool:
        """``put`` of the payload ``b"".join(parts)`` (bytes-likes), copied in part by part."""
        views = [memoryview(p).cast("B") for p in parts]
        n = HEADER.size + sum(len(v) for v in views)
        r = self._reserve(n)
        if r is None:
            return False
        off, head = r
        HEADER.pack_into(self._buf, off, n, kind, flags, topic, time_ns)
        pos = off + HEADER.size
        for v in views:
            self._buf[pos:pos + len(v)] = v
            pos += len(v)
        self.head = head + ((n + 7) & ~7)
        return True

    def _reserve(self, n: int) -> tuple[int, int] | None:
        """Room for a record of ``n`` bytes: (the offset to write it at, the position it
        starts at), after a wrap marker if it would cross the end; None if there is none."""
        need, wrap = self._need(n)
        head, cap = self.head, self.capacity
        if head + need - self._tail_seen > cap:
            self._tail_seen = int(self._tail[0])
            if head + need - self._tail_seen > cap:
                return None
        off = head % cap
        if wrap:
            _LEN.pack_into(self._buf, off, 0)                  # wrap marker
            return 0, head + cap - off
        return off, head

    def _need(self, n: int, head: int | None = None) -> tuple[int, bool]:
        """(bytes of ring a record of ``n`` bytes at ``head`` takes, whether it wraps)."""
        size = (n + 7) & ~7
        to_end = self.capacity - (self.head if head is None else head) % self.capacity
        return (size, False) if size <= to_end else (size + to_end, True)

    def fits(self, payload_lengths) -> bool:
        """Whether records of these payload lengths, one after the other, would all be taken
        now (then ``put`` / ``put_parts`` of them in that order succeed: only the producer
        takes space)."""
        head = self.head
        for length in payload_lengths:
            head += self._need(HEADER.size + length, head)[0]
        if head - self._tail_seen > self.capacity:
            self._tail_seen = int(self._tail[0])
        return head - self._tail_seen <= self.capacity

    def used(self) -> int:
        """Bytes not yet released by the consumer (producer side, from the shared tail)."""
        return self.head - int(self._tail[0])

    @staticmethod
    def commit(fd: int, head: int) -> bool:
        """Publish ``head`` on the pipe ``fd`` (non-blocking: False if the pipe is full)."""
        try:
            os.write(fd, _POS.pack(head))
            return True
        except BlockingIOError:
            return False

    # -- consumer ---------------------------------------------------------------------------
    def records(self, head: int):
        """Yield the records from ``tail`` up to the published ``head``; ``tail`` advances
        as they are yielded (``release`` hands the space back)."""
        cap, buf = self.capacity, self._buf
        pos = self.tail
        while pos < head:
            off = pos % cap
            n = _LEN.unpack_from(buf, off)[0]
            if n == 0:
                pos += cap - off
                continue
            _, kind, flags, topic, t = HEADER.unpack_from(buf, off)
            data = bytes(buf[off + HEADER.size:off + n])
            pos += (n + 7) & ~7
            self.tail = pos
            yield Record(kind, flags, topic, t, data)
        self.tail = pos

    def release(self) -> None:
        """Give the space of the records read so far back to the producer."""
        self._tail[0] = self.tail

    @staticmethod
    def heads(data: bytes) -> tuple[int | None, bytes]:
        """(newest head, incomplete remainder) of bytes read from the commit pipe."""
        k = len(data) // 8
        head = _POS.unpack_from(data, 8 * (k - 1))[0] if k else None
        return head, data[8 * k:]

    def close(self) -> None:
        self._buf.release()
        del self._tail
        try:
            self._mm.close()
        except BufferError:               # a record memoryview still alive: leave it to GC
            pass
