"""The serial rig's protocol: framing, CRC, resynchronisation, and the firmware's state machine."""

import pytest

from pma_epsmc.driver import protocol as P
from pma_epsmc.driver.emulator import DAC, Event, Firmware, PairBoardRig, VENT_CODE, vented_at
from pma_epsmc.sim.pair import SimPair
from pma_epsmc.sim.rig import SimRig


def sample_frame(seq=1):
    return P.encode(P.Type.SAMPLE, seq, P.pack(P.Sample(10, 2000, 7, 1, 3, 0)))


def test_crc_matches_the_ccitt_false_check_value():
    assert P.crc16(b"123456789") == 0x29B1


def test_frame_round_trips():
    frames = P.Decoder().feed(sample_frame(42))
    assert frames == [P.Frame(P.Type.SAMPLE, 42, P.pack(P.Sample(10, 2000, 7, 1, 3, 0)))]


def test_sample_payload_round_trips():
    s = P.Sample(123456, 65535, 4095, 3, 65000, 9)
    assert P.unpack(P.Sample, P.pack(s)) == s


def test_info_payload_round_trips():
    i = P.Info(1, 16, 12, 0, 5_000_000, -10_000_000, 10_000_000, 1000, 100)
    assert P.unpack(P.Info, P.pack(i)) == i


def test_wrong_payload_length_is_an_error():
    with pytest.raises(ValueError):
        P.unpack(P.Sample, b"\x00\x01")


def test_frame_split_across_reads_is_decoded():
    d = P.Decoder()
    f = sample_frame()
    assert d.feed(f[:3]) == [] and len(d.feed(f[3:])) == 1


def test_garbage_before_a_frame_is_skipped_and_counted():
    d = P.Decoder()
    frames = d.feed(b"\x00\xa5\x13\x37" + sample_frame())
    assert (len(frames), d.garbage) == (1, 4)


def test_crc_error_drops_the_frame_and_counts():
    d = P.Decoder()
    bad = bytearray(sample_frame())
    bad[-1] ^= 0xFF
    frames = d.feed(bytes(bad) + sample_frame(2))
    assert ([f.seq for f in frames], d.bad_frames) == ([2], 1)


def test_impossible_length_is_a_bad_frame():
    d = P.Decoder()
    d.feed(P.SYNC + bytes([P.Type.SAMPLE, 0, 0, 200]) + sample_frame())
    assert d.bad_frames == 1


def test_oversized_payload_cannot_be_encoded():
    with pytest.raises(ValueError):
        P.encode(P.Type.SAMPLE, 0, bytes(P.MAX_PAYLOAD + 1))


class Host:
    """The host side of a conversation with :class:`Firmware`, in one process."""

    def __init__(self, timeout_ms=100, valves=1):
        rig = PairBoardRig(SimPair()) if valves == 2 else SimRig()
        self.fw = Firmware(rig, timeout_ms, valves=valves)
        self.decoder = P.Decoder()
        self.seq = 0
        self.t = 0.0

    def send(self, ftype, payload=b""):
        self.seq += 1
        return self.decoder.feed(self.fw.receive(P.encode(ftype, self.seq, payload), self.t))

    def tick(self, dt=0.001):
        self.t += dt
        (frame,) = self.decoder.feed(self.fw.tick(self.t))
        return P.unpack(P.Sample, frame.payload)


def test_hello_answers_info():
    (frame,) = Host().send(P.Type.HELLO)
    assert P.unpack(P.Info, frame.payload).version == P.VERSION


def test_command_before_arm_is_refused():
    (frame,) = Host().send(P.Type.COMMAND, P.pack_u16(2000))
    assert P.unpack(P.Nak, frame.payload).reason == P.NakReason.NOT_ARMED


def test_armed_command_reaches_the_valve():
    h = Host()
    h.send(P.Type.ARM, P.pack_u16(100))
    h.send(P.Type.COMMAND, P.pack_u16(2000))
    assert h.tick().dac == 2000


def test_sample_acknowledges_the_last_host_frame():
    h = Host()
    h.send(P.Type.HEARTBEAT)
    assert h.tick().ack_seq == h.seq


def test_command_is_capped_at_the_dac_range():
    h = Host()
    h.send(P.Type.ARM, P.pack_u16(100))
    h.send(P.Type.COMMAND, P.pack_u16(0xFFFF))
    assert h.tick().dac == DAC.maxcode


def test_silence_past_the_timeout_vents_and_flags():
    h = Host()
    h.send(P.Type.ARM, P.pack_u16(20))
    h.send(P.Type.COMMAND, P.pack_u16(3000))
    for _ in range(25):
        s = h.tick()
    assert (s.dac, s.flags) == (VENT_CODE, P.Flag.TIMEOUT)


def test_traffic_within_the_timeout_keeps_the_valve():
    h = Host()
    h.send(P.Type.ARM, P.pack_u16(20))
    h.send(P.Type.COMMAND, P.pack_u16(3000))
    for k in range(60):
        if k % 10 == 0:
            h.send(P.Type.HEARTBEAT)
        s = h.tick()
    assert (s.dac, s.flags) == (3000, P.Flag.ARMED)


def test_vent_disarms():
    h = Host()
    h.send(P.Type.ARM, P.pack_u16(100))
    h.send(P.Type.COMMAND, P.pack_u16(3000))
    h.send(P.Type.VENT)
    s = h.tick()
    assert (s.dac, s.flags) == (VENT_CODE, 0)


def test_arm_grants_at_most_the_firmware_timeout():
    h = Host(timeout_ms=50)
    h.send(P.Type.ARM, P.pack_u16(5000))
    assert h.fw.timeout == pytest.approx(0.05)


def test_corrupt_host_frames_are_reported_in_samples():
    h = Host()
    bad = bytearray(P.encode(P.Type.HEARTBEAT, 1))
    bad[-2] ^= 0x55
    h.fw.receive(bytes(bad), 0.0)
    assert h.tick().rx_errors == 1


def test_sensor_volts_follow_the_rig_position():
    h = Host()
    s = h.tick()
    volts = s.adc * 5.0 / 0xFFFF
    assert volts == pytest.approx(0.5 + h.fw.rig.x / 0.03, abs=0.01)


def test_vented_at_reads_when_the_valve_was_vented_for_good():
    ev = [Event(0.0, "start", 0, 5e3, ""), Event(1.0, "dac", 800, 1e5, ""),
          Event(2.0, "dac", 0, 5e3, ""), Event(3.0, "dac", 900, 1.1e5, ""),
          Event(4.0, "timeout", 0, 5e3, "")]
    assert (vented_at(ev, 1.5), vented_at(ev, 4.5), vented_at(ev[:4], 1.5)) == (4.0, 4.5, None)


def slewing_host(step, valves=1):
    """Return an armed :class:`Host` whose board slews at most ``step`` codes per period."""
    h = Host(valves=valves)
    h.send(P.Type.ARM, P.pack_u16(100))
    (ack,) = h.send(P.Type.SLEW, P.pack_u16(step))
    assert P.unpack(P.Ack, ack.payload) == P.Ack(P.Type.SLEW, h.seq)
    return h


def test_a_burst_of_commands_read_in_one_period_moves_the_valve_one_step_per_period():
    # The link delivered five rate-limited COMMANDs at once: the valve still
    # moves at most ``step`` codes per board period (issue 7).
    h = slewing_host(10)
    burst = b"".join(P.encode(P.Type.COMMAND, 10 + i, P.pack_u16(10 * i)) for i in range(1, 6))
    h.fw.receive(burst, h.t)
    assert [h.tick().dac for _ in range(6)] == [10, 20, 30, 40, 50, 50]


def test_slew_limits_each_valve_of_a_pair():
    h = slewing_host(10, valves=2)
    h.send(P.Type.COMMAND, P.pack_codes([3000, 25]))
    s = [h.tick() for _ in range(3)]
    assert [(x.dac, x.dac2) for x in s] == [(10, 10), (20, 20), (30, 25)]


def test_a_vent_is_not_slew_limited():
    h = slewing_host(10)
    h.send(P.Type.COMMAND, P.pack_u16(100))
    assert [h.tick().dac for _ in range(10)][-1] == 100
    h.send(P.Type.VENT)
    assert h.tick().dac == VENT_CODE


def test_the_command_timeout_vents_at_once_under_a_slew_limit():
    h = slewing_host(10)
    h.send(P.Type.COMMAND, P.pack_u16(100))
    for _ in range(10):
        h.tick()
    h.tick(0.2)  # past the 100 ms timeout
    assert h.fw.code == VENT_CODE and h.fw.timed_out


def test_hello_clears_the_slew_limit():
    h = slewing_host(10)
    h.send(P.Type.HELLO)
    h.send(P.Type.ARM, P.pack_u16(100))
    h.send(P.Type.COMMAND, P.pack_u16(1000))
    assert h.tick().dac == 1000
