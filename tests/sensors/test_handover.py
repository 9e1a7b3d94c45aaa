"""Hand-over to the controller: the record survives the trip, NoMeasurement keeps its reason, a second
process reads it, and the seqlock never hands out a torn record.

Speed is a benchmark (harness/benchmarks/sway.py: ``sway.handover.*``), not asserted here.
"""
from __future__ import annotations

import multiprocessing as mp
import struct

import pytest

from sensors.common import NoMeasurement
from sensors.handover import (
    RECORD,
    DatagramPublisher,
    DatagramSubscriber,
    SeqlockPublisher,
    SeqlockSubscriber,
    decode,
    encode,
    measure_roundtrip,
)
from sensors.sway.contract import REASONS, ImageLine, SwayReading

READING = SwayReading(sway_deg=3.25, confidence=0.97, sigma_deg=0.004, timestamp_s=12.5, timings_ms={},
                      line=ImageLine(330.0, 260.0, 0.05, 0.9987), image_angle_deg=3.25,
                      rate_deg_s=-11.5, filtered_deg=3.24)


def test_record_is_64_bytes():
    assert RECORD.size == 64


def test_encode_decode_reading_and_no_measurement():
    m = decode(7, encode(READING))
    assert (m.seq, m.sway_deg, m.rate_deg_s, m.filtered_deg, m.confidence, m.timestamp_s, m.reason) == \
        (7, 3.25, -11.5, 3.24, 0.97, 12.5, None)
    for reason in REASONS:
        n = decode(1, encode(NoMeasurement(reason)))
        assert n.sway_deg is None and n.rate_deg_s is None and n.reason == reason
    assert decode(1, encode(NoMeasurement("something_new"))).reason == "other"


def test_no_rate_stays_none():
    plain = SwayReading(1.0, 0.9, 0.01, 0.0, {}, ImageLine(0, 0, 0, 1), 1.0)
    m = decode(1, encode(plain))
    assert m.sway_deg == 1.0 and m.rate_deg_s is None and m.filtered_deg is None


def test_seqlock_latest_value_semantics_in_process():
    with SeqlockPublisher() as pub:
        sub = SeqlockSubscriber(pub.name)
        assert sub.read_latest() is None
        pub.publish(NoMeasurement("frame_black"))
        pub.publish(READING)
        m = sub.read_latest()
        assert m.sway_deg == 3.25 and m.seq == 2          # the newest; the older one was overwritten
        assert sub.read_latest() is None                   # nothing new since
        sub.close()


@pytest.mark.parametrize("transport", ["seqlock", "datagram"])
def test_round_trip_through_a_real_second_process(transport):
    """A spawned interpreter echoes every record; all come back, in order, within the timeout."""
    times = measure_roundtrip(50, transport=transport, payload=READING)
    assert len(times) == 50 and all(t > 0 for t in times)


def _hammer(name: str, n: int) -> None:
    pub_buf = SeqlockSubscriber(name)._buf          # write through a raw mapping, like the publisher
    seq = 0
    for i in range(1, n + 1):
        struct.pack_into("<Q", pub_buf, 0, seq + 1)
        # every field carries i, so a torn record would mix two values
        pub_buf[8:64] = struct.pack("<QdddddHH4x", i, i, i, i, i, i, 0, 7)   # valid, rate, filtered
        struct.pack_into("<Q", pub_buf, 0, seq + 2)
        seq += 2


def test_seqlock_never_returns_a_torn_record():
    """Another process writes as fast as it can while this one reads: every record read is consistent."""
    with SeqlockPublisher() as pub:
        ctx = mp.get_context("spawn")
        proc = ctx.Process(target=_hammer, args=(pub.name, 50_000), daemon=True)
        sub = SeqlockSubscriber(pub.name)
        proc.start()
        seen = 0
        while proc.is_alive() or seen == 0:
            m = sub.read_latest()
            if m is not None:
                i = m.publish_ns
                assert m.timestamp_s == m.sway_deg == m.rate_deg_s == m.filtered_deg == m.confidence == float(i)
                seen += 1
            if seen > 20_000:
                break
        proc.join(10)
        sub.close()
        assert seen > 0


def test_datagram_publisher_never_blocks_without_a_reader():
    pub = DatagramPublisher("nobody-listens-here")
    for _ in range(10):
        pub.publish(READING)
    assert pub.dropped == 10
    pub.close()


def test_datagram_in_process():
    sub = DatagramSubscriber("test-in-process")
    pub = DatagramPublisher("test-in-process")
    pub.publish(READING)
    m = sub.recv(timeout_s=1.0)
    assert m.sway_deg == 3.25 and m.seq == 1
    pub.close()
    sub.close()


def test_the_sensor_publishes_every_result_and_times_it():
    """With a publisher the sensor hands over readings and NoMeasurements alike; 'handover' is timed."""
    from rope_synth import PAPER_LAB_PIVOT_PX, RopeScene, at, render

    from sensors.sway import RopeSwaySensor, SwayCalibration

    cal = SwayCalibration(roi_rows=(200, 320), pivot_px=PAPER_LAB_PIVOT_PX)
    with SeqlockPublisher() as pub:
        sub = SeqlockSubscriber(pub.name)
        sensor = RopeSwaySensor(cal, publisher=pub)
        r = sensor.measure(render(at(RopeScene(), 2.0), timestamp_s=4.0))
        m = sub.read_latest()
        assert r and "handover" in r.timings_ms and m.sway_deg == r.sway_deg and m.timestamp_s == 4.0
        sensor.measure(render(RopeScene(rope=None)))
        assert sub.read_latest().reason == "rope_not_found"
        sub.close()
