"""Hand each sway result to the controller process with bounded latency (the paper's step 6 took 31 ms).

Two transports, one fixed 64-byte record (:data:`RECORD`):

* :class:`SeqlockPublisher` / :class:`SeqlockSubscriber`: a shared-memory slot guarded by a
  sequence lock. The writer never waits (two counter stores around a 56-byte copy, about a
  microsecond); the reader polls at its own pace and always gets the latest complete record, or
  sees that it raced the writer and reads again. Latest-value semantics, which is what a
  controller cycle wants: a stale angle queued behind a newer one is worth nothing.
* :class:`DatagramPublisher` / :class:`DatagramSubscriber`: a local (AF_UNIX) datagram socket for
  a controller that would rather block in ``recv`` than poll; non-blocking send, a full queue drops
  the record (counted) instead of stalling the sensor.

:func:`measure_roundtrip` times publish -> another process -> back (harness/benchmarks/sway.py);
one way is about half of it. Which to use: on idle cores the seqlock is the fastest (a few
microseconds round trip), but a *spinning* reader on a busy machine gets descheduled, and then
its latency is the scheduler's (median ~0.5 ms measured on the shared 2-core box, p99 ~5 ms);
a reader blocked in ``recv`` is woken by the kernel at once (~20 us round trip there). A
controller that reads the slot once per control cycle, without spinning, gets the seqlock's
best case: no wait at all, the newest value.

Memory ordering: the seqlock relies on stores becoming visible in program order (x86-64 TSO).
CPython offers no fences; on a weakly ordered CPU (ARM) use the datagram transport.
"""
from __future__ import annotations

import mmap
import multiprocessing as mp
import os
import socket
import struct
import time
from dataclasses import dataclass
from multiprocessing import shared_memory

from sensors.common import NoMeasurement, SensorInputError
from sensors.sway.contract import REASONS, SwayResult

#: seq u64 (seqlock only), publish time u64 [ns, CLOCK_MONOTONIC], frame timestamp f64 [s],
#: sway f64 [deg], rate f64 [deg/s], filtered f64 [deg], confidence f64, reason u16, flags u16.
RECORD = struct.Struct("<QQdddddHH4x")
_SEQ = struct.Struct("<Q")
_PAYLOAD = struct.Struct("<QdddddHH4x")       # RECORD without the sequence number
FLAG_VALID, FLAG_RATE, FLAG_FILTERED, FLAG_STOP = 1, 2, 4, 0x8000
_REASON_CODES = {name: i + 1 for i, name in enumerate(REASONS)}
_REASON_NAMES = {i: n for n, i in _REASON_CODES.items()}
_OTHER_REASON = 0xFFFF


@dataclass(frozen=True)
class HandoverMessage:
    """One record as the controller receives it.

    ``sway_deg`` is None when the sensor had no measurement, ``reason`` then says why (a key of
    :data:`sensors.sway.contract.REASONS`, or ``"other"``). ``publish_ns`` is the sensor's
    ``time.monotonic_ns()`` at publication, comparable across processes on one machine.
    """

    seq: int
    publish_ns: int
    timestamp_s: float
    sway_deg: float | None
    rate_deg_s: float | None
    filtered_deg: float | None
    confidence: float
    reason: str | None
    stop: bool = False


def encode(result: SwayResult | None, *, stop: bool = False) -> bytes:
    """The payload (RECORD without seq) for a reading or a NoMeasurement; ``None`` + ``stop`` ends a reader."""
    now = time.monotonic_ns()
    if stop or result is None:
        return _PAYLOAD.pack(now, 0.0, 0.0, 0.0, 0.0, 0.0, 0, FLAG_STOP)
    if not result:
        code = _REASON_CODES.get(getattr(result, "reason", ""), _OTHER_REASON)
        return _PAYLOAD.pack(now, 0.0, 0.0, 0.0, 0.0, 0.0, code, 0)
    flags = FLAG_VALID
    rate = result.rate_deg_s
    filt = result.filtered_deg
    if rate is not None:
        flags |= FLAG_RATE
    if filt is not None:
        flags |= FLAG_FILTERED
    return _PAYLOAD.pack(now, result.timestamp_s, result.sway_deg, 0.0 if rate is None else rate,
                         0.0 if filt is None else filt, result.confidence, 0, flags)


def decode(seq: int, payload: bytes) -> HandoverMessage:
    """A received payload as a :class:`HandoverMessage`."""
    pub, ts, sway, rate, filt, conf, code, flags = _PAYLOAD.unpack(payload)
    valid = bool(flags & FLAG_VALID)
    return HandoverMessage(seq, pub, ts, sway if valid else None, rate if flags & FLAG_RATE else None,
                           filt if flags & FLAG_FILTERED else None, conf if valid else 0.0,
                           None if valid or flags & FLAG_STOP else _REASON_NAMES.get(code, "other"),
                           bool(flags & FLAG_STOP))


# --- shared memory with a sequence lock ---------------------------------------------------------

class SeqlockPublisher:
    """The sensor side of a shared-memory slot; ``publish`` never blocks. Create it before readers attach."""

    def __init__(self, name: str | None = None) -> None:
        self.shm = shared_memory.SharedMemory(name=name, create=True, size=RECORD.size)
        self.name = self.shm.name
        self._buf = self.shm.buf
        self._buf[:RECORD.size] = bytes(RECORD.size)
        self.seq = 0

    def publish(self, result: SwayResult | None, *, stop: bool = False) -> None:
        payload = encode(result, stop=stop)
        s = self.seq
        _SEQ.pack_into(self._buf, 0, s + 1)          # odd: a write is in progress
        self._buf[8:RECORD.size] = payload
        _SEQ.pack_into(self._buf, 0, s + 2)          # even: the record is complete
        self.seq = s + 2

    def close(self) -> None:
        self._buf = None
        self.shm.close()
        try:
            self.shm.unlink()
        except FileNotFoundError:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class SeqlockSubscriber:
    """The controller side: ``read_latest`` returns the newest complete record not yet seen, or None."""

    def __init__(self, name: str) -> None:
        self._mm, self.shm = None, None
        path = "/dev/shm/" + name.lstrip("/")
        if os.path.exists(path):
            # Map the segment directly: attaching through SharedMemory would register it with
            # Python's resource tracker, which then unlinks or double-counts the publisher's segment.
            fd = os.open(path, os.O_RDWR)
            try:
                self._mm = mmap.mmap(fd, RECORD.size)
            finally:
                os.close(fd)
            self._buf = memoryview(self._mm)
        else:  # not Linux: the portable way, tracker caveats and all
            self.shm = shared_memory.SharedMemory(name=name, create=False)
            self._buf = self.shm.buf
        self.last_seq = 0
        self.retries = 0

    def read_latest(self) -> HandoverMessage | None:
        buf = self._buf
        while True:
            s1 = _SEQ.unpack_from(buf, 0)[0]
            if s1 == self.last_seq:
                return None
            if s1 & 1:
                self.retries += 1
                continue
            payload = bytes(buf[8:RECORD.size])
            if _SEQ.unpack_from(buf, 0)[0] == s1:
                self.last_seq = s1
                return decode(s1 // 2, payload)
            self.retries += 1                     # the writer overtook us: read again

    def wait_next(self, timeout_s: float = 1.0) -> HandoverMessage | None:
        """Spin until a new record arrives (a controller thread's busy wait); None after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        n = 0
        while True:
            m = self.read_latest()
            if m is not None:
                return m
            n += 1
            if n & 0x3FF == 0:
                if time.monotonic() > deadline:
                    return None
                os.sched_yield()                  # be fair to a sensor sharing the core

    def close(self) -> None:
        if self._buf is not None:
            self._buf.release()
        self._buf = None
        if self._mm is not None:
            self._mm.close()
        if self.shm is not None:
            self.shm.close()


# --- local datagram socket ---------------------------------------------------------------------

def _address(name: str) -> str:
    # Linux abstract namespace: no file to clean up, gone with the last socket
    return "\0craneval-" + name


class DatagramPublisher:
    """Sensor side of an AF_UNIX datagram socket; a full receive queue drops the record (``dropped``)."""

    def __init__(self, name: str) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.address = _address(name)
        self.seq = 0
        self.dropped = 0

    def publish(self, result: SwayResult | None, *, stop: bool = False) -> None:
        self.seq += 1
        try:
            self.sock.sendto(_SEQ.pack(self.seq) + encode(result, stop=stop), self.address)
        except (BlockingIOError, ConnectionRefusedError, FileNotFoundError):
            self.dropped += 1

    def close(self) -> None:
        self.sock.close()


class DatagramSubscriber:
    """Controller side: binds the address; ``recv`` blocks up to ``timeout_s``."""

    def __init__(self, name: str) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(_address(name))

    def recv(self, timeout_s: float | None = 1.0) -> HandoverMessage | None:
        self.sock.settimeout(timeout_s)
        try:
            data = self.sock.recv(RECORD.size)
        except socket.timeout:
            return None
        return decode(_SEQ.unpack_from(data, 0)[0], data[8:])

    def close(self) -> None:
        self.sock.close()


# --- a second process that echoes, to measure the round trip --------------------------------------

def _echo_seqlock(name_in: str, name_out: str, ready) -> None:
    sub = SeqlockSubscriber(name_in)
    out = SeqlockSubscriber(name_out)       # attach to the parent's return slot as a raw writer
    buf = out._buf
    ready.set()
    seq = 0
    while True:
        m = sub.wait_next(timeout_s=10.0)
        if m is None or m.stop:
            break
        # echo the record unchanged through the return slot, seqlocked like any writer
        _SEQ.pack_into(buf, 0, seq + 1)
        buf[8:RECORD.size] = sub._buf[8:RECORD.size]
        _SEQ.pack_into(buf, 0, seq + 2)
        seq += 2
    sub.close()
    out.close()


def _echo_datagram(name_in: str, name_out: str, ready) -> None:
    sub = DatagramSubscriber(name_in)
    out = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    ready.set()
    while True:
        sub.sock.settimeout(10.0)
        try:
            data = sub.sock.recv(RECORD.size)
        except socket.timeout:
            break
        out.sendto(data, _address(name_out))
        if _PAYLOAD.unpack_from(data, 8)[7] & FLAG_STOP:
            break
    sub.close()
    out.close()


def measure_roundtrip(n: int, *, transport: str = "seqlock", payload: SwayResult | None = None,
                      interval_s: float = 0.0) -> list[float]:
    """Round-trip times [ms] of ``n`` records: publish here, a second process echoes, read here.

    The echo process is started with ``spawn`` (a fresh interpreter, as a controller would be).
    Both ends busy-wait for the seqlock, so on a 2-core machine other load shows up in the tail.
    """
    if transport not in ("seqlock", "datagram"):
        raise SensorInputError(f"transport {transport!r}: use 'seqlock' or 'datagram'")
    ctx = mp.get_context("spawn")
    ready = ctx.Event()
    tag = f"{os.getpid()}-{time.monotonic_ns() % 10**9}"
    payload = payload if payload is not None else NoMeasurement("rope_not_found")
    out: list[float] = []
    if transport == "seqlock":
        pub, back = SeqlockPublisher(), SeqlockPublisher()
        proc = ctx.Process(target=_echo_seqlock, args=(pub.name, back.name, ready), daemon=True)
        proc.start()
        try:
            if not ready.wait(30):
                raise RuntimeError("the echo process did not start")
            sub = SeqlockSubscriber(back.name)
            for _ in range(n):
                t0 = time.perf_counter_ns()
                pub.publish(payload)
                if sub.wait_next(timeout_s=5.0) is None:
                    raise RuntimeError("the echo process stopped answering")
                out.append((time.perf_counter_ns() - t0) * 1e-6)
                if interval_s:
                    time.sleep(interval_s)
            pub.publish(None, stop=True)
            sub.close()
        finally:
            proc.join(5)
            if proc.is_alive():
                proc.terminate()
            pub.close()
            back.close()
    else:
        back = DatagramSubscriber(f"back-{tag}")
        proc = ctx.Process(target=_echo_datagram, args=(f"out-{tag}", f"back-{tag}", ready), daemon=True)
        proc.start()
        try:
            if not ready.wait(30):
                raise RuntimeError("the echo process did not start")
            pub = DatagramPublisher(f"out-{tag}")
            for _ in range(n):
                t0 = time.perf_counter_ns()
                pub.publish(payload)
                if back.recv(timeout_s=5.0) is None:
                    raise RuntimeError("the echo process stopped answering")
                out.append((time.perf_counter_ns() - t0) * 1e-6)
                if interval_s:
                    time.sleep(interval_s)
            pub.publish(None, stop=True)
            pub.close()
        finally:
            proc.join(5)
            if proc.is_alive():
                proc.terminate()
            back.close()
    return out
