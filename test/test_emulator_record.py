"""
The emulator's record carries its loop's lateness with each VENT it reads during a fault.

The emulated board's periods are a loop a loaded machine wakes late; a time
measured from a fault to a VENT the board read holds that lateness, which is
the test rig's, not the host's (docs/serial-protocol.md).  The emulator here
runs on a pseudo-terminal with this test as the host; waits are on conditions.
"""

import os
import threading
import time
import tty

from pma_epsmc.driver import protocol as P
from pma_epsmc.driver.emulator import ADC, Emulator, Event, LATE_DETAIL, read_record
from pma_epsmc.sim.rig import SimRig


def test_a_late_detail_reads_back_and_any_other_detail_is_no_lateness():
    assert Event(0.0, "vent", 0, 0.0, LATE_DETAIL.format(1.25)).late == 1.25e-3
    assert Event(0.0, "vent", 0, 0.0, "").late == 0.0
    assert Event(0.0, "arm", 0, 0.0, "timeout 100 ms").late == 0.0


def test_a_vent_during_a_fault_carries_the_lateness_and_one_before_it_none(tmp_path):
    path = tmp_path / "valve.csv"
    record = path.open("w", encoding="utf-8")
    emulator = Emulator(SimRig(), record=record, fault="rail_hi", fault_at=1e9)
    thread = threading.Thread(target=emulator.run, args=(10.0,), daemon=True)
    thread.start()
    host = os.open(emulator.port, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(host)
    decoder = P.Decoder()

    def samples():
        os.set_blocking(host, False)
        try:
            data = os.read(host, 4096)
        except BlockingIOError:
            data = b""
        return [P.unpack(P.Sample, f.payload) for f in decoder.feed(data)
                if f.type == P.Type.SAMPLE]

    def wait_sample(predicate):
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            if any(predicate(s) for s in samples()):
                return True
            time.sleep(1e-3)
        return False

    try:
        os.write(host, P.encode(P.Type.HELLO, 0))
        os.write(host, P.encode(P.Type.ARM, 1, P.pack_u16(5000)))
        assert wait_sample(lambda s: s.flags & P.Flag.ARMED)
        emulator.trigger_fault()
        assert wait_sample(lambda s: s.adc == ADC.maxcode)
        os.write(host, P.encode(P.Type.VENT, 2))
        assert wait_sample(lambda s: not s.flags & P.Flag.ARMED)
    finally:
        emulator.stop()
        thread.join(5.0)
        os.close(host)
        record.close()
    events = read_record(path)
    (fault,) = [e for e in events if e.event == "fault"]
    before = [e for e in events if e.event in ("hello", "vent") and e.t < fault.t]
    after = [e for e in events if e.event == "vent" and e.t > fault.t]
    assert [e.detail for e in before] == [""]  # the HELLO's vent
    assert after and all(e.detail.startswith("board late") and e.late >= 0.0 for e in after)


def test_a_record_read_while_a_line_is_half_written_leaves_that_line_out(tmp_path):
    path = tmp_path / "valve.csv"
    path.write_text("1.000000,dac,1,5120.9,\n1.001000,da", encoding="utf-8")
    events = read_record(path)
    assert [(e.t, e.event, e.code) for e in events] == [(1.0, "dac", 1)]
