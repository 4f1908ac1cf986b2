"""ardupilot/scripts/sailmpc_servo.lua on ArduPilot Rover's real SITL firmware (a sailboat,
SERVO1_FUNCTION 26 ground steering, SERVO4_FUNCTION 89 mainsail): the companion (system 1,
component 191, on SERIAL1) sends MAV_CMD_USER_1 (rudder us, sail us, hold ms) and the script
lays the pulses over ArduPilot's outputs only while armed in AUTO, refuses them otherwise, and
ArduPilot has its outputs back within 1 s of the FC's clock when the companion goes quiet or the
ground station changes mode. Times are the FC's (SERVO_OUTPUT_RAW.time_usec): the firmware runs
at a speed-up.

The part of the contract the emulator (`sailmpc physics`) implements too is tested on both in
test_fc_conformance.py: refused when disarmed or in HOLD, bad pulses DENIED, DO_SET_SERVO on the
assigned outputs refused, accepted in AUTO and handed back when quiet. Here are the tests that
only ArduPilot can run today: the mode change while sending, the hold time param3, a missing
output function. They share one firmware run (module fixture); each sets the state it needs.
"""

import time

from ardupilot_fc import HOLD
from test_fc_conformance import (  # the contract's helpers
    ACCEPTED, FAILED, RESULT_NAMES, RUDDER, SAIL, TEMPORARILY_REJECTED, USER_1, Sender, count,
    is_commanded, outputs, wait_fc,
)


def ensure_auto(fc):
    fc.engage()


def test_mode_change_to_hold_while_sending_releases(ardupilot_fc):
    fc = ardupilot_fc
    ensure_auto(fc)
    text_start = fc.gcs.mark()
    with Sender(fc) as sender:
        fc.companion.wait("COMMAND_ACK", 5, lambda a: a.command == USER_1 and a.result == ACCEPTED,
                          start=sender.ack_start, what="an ACCEPTED USER_1 in AUTO")
        fc.servo(5, cond=lambda s: (s.servo1_raw, s.servo4_raw) == (RUDDER, SAIL))
        before_mode_us = fc.fc_time_us()
        servo_start = fc.gcs.mark()
        fc.set_mode(HOLD)
        ack_after_mode = fc.companion.mark()
        wait_fc(fc, 1.5)
    time.sleep(0.1)
    after = sender.results(ack_after_mode)
    print(f"HOLD while sending: ACKs before {count(sender.results()[:len(sender.results()) - len(after)])}, "
          f"after the mode change {count(after)}")
    assert after and set(after) == {TEMPORARILY_REJECTED}, (
        f"after the mode change to HOLD: USER_1 ACKs {count(after)}, want all TEMPORARILY_REJECTED")
    free = fc.servo(5, start=servo_start, cond=lambda s: not is_commanded(s))
    handback = (free.time_usec - before_mode_us) / 1e6
    print(f"hand-back after the mode change: {handback:.3f} s FC clock; then {outputs(free)}")
    assert handback <= 1.0, f"outputs still commanded {handback:.3f} s (FC) after the mode change"
    back = [s for s in fc.gcs.since(servo_start, "SERVO_OUTPUT_RAW")
            if s.time_usec > free.time_usec and is_commanded(s)]
    assert not back, f"commanded values came back in HOLD: {outputs(back[0])}"
    m, _ = fc.gcs.wait("STATUSTEXT", 5, lambda t: t.text == "sailmpc: companion released", start=text_start,
                       fail=False)
    assert m is not None, f"no STATUSTEXT 'sailmpc: companion released'; saw {fc.gcs.texts(text_start)}"
    released = [t for t in fc.gcs.texts(text_start) if t == "sailmpc: companion released"]
    assert len(released) == 1, f"'companion released' {len(released)} times, want once: {fc.gcs.texts(text_start)}"
    assert fc.mode() == HOLD


def test_hold_time_is_param3(ardupilot_fc):
    """param3 200 ms, sent at 10-20 Hz: the pulses hold without a gap while sent, and ArduPilot
    has its outputs back 0.2 s (FC) after the last command, not the default 0.6 s."""
    fc = ardupilot_fc
    ensure_auto(fc)
    with Sender(fc, hold_ms=200, period_ms=50) as sender:
        fc.servo(5, cond=lambda s: (s.servo1_raw, s.servo4_raw) == (RUDDER, SAIL))
        servo_start = fc.gcs.mark()
        wait_fc(fc, 1.0)
    last_sent_us = sender.sent_fc_us[-1]
    free = fc.servo(5, start=servo_start, cond=lambda s: s.time_usec > last_sent_us and not is_commanded(s))
    handback = (free.time_usec - last_sent_us) / 1e6
    time.sleep(0.1)
    results = sender.results()
    print(f"hold 200 ms: {len(sender.sent_fc_us)} sent, ACKs {count(results)}, hand-back {handback:.3f} s FC clock")
    assert set(results) == {ACCEPTED}, f"USER_1 ACKs {count(results)}, want all ACCEPTED"
    during = [s for s in fc.gcs.since(servo_start, "SERVO_OUTPUT_RAW") if s.time_usec <= last_sent_us]
    gaps = [s for s in during if (s.servo1_raw, s.servo4_raw) != (RUDDER, SAIL)]
    assert not gaps, f"while sending with a 200 ms hold: {outputs(gaps[0])}"
    assert 0.19 <= handback <= 0.4, f"with a 200 ms hold the outputs were ArduPilot's {handback:.3f} s (FC) later"


def test_missing_output_function_fails_with_text(tmp_path):
    """SERVO4_FUNCTION 0 (no mainsail output): a mainsail pulse is FAILED, with one STATUSTEXT
    naming function 89 however often it is sent; a rudder pulse alone is still judged (here,
    disarmed: TEMPORARILY_REJECTED)."""
    from ardupilot_fc import FC

    parm = tmp_path / "no_mainsail.parm"
    parm.write_text("SERVO4_FUNCTION 0\n")
    fc = FC(extra_defaults=[parm])
    try:
        fc.gcs.wait("STATUSTEXT", 10, lambda t: t.text == "sailmpc: servo script running", start=0,
                    what="STATUSTEXT 'sailmpc: servo script running'")
        text_start = fc.gcs.mark()
        results = []
        for _ in range(5):
            start = fc.companion.mark()
            fc.user_1(RUDDER, SAIL)
            ack, _ = fc.companion.wait("COMMAND_ACK", 5, lambda a: a.command == USER_1, start=start,
                                       what="COMMAND_ACK for USER_1")
            results.append(ack.result)
        assert set(results) == {FAILED}, f"mainsail pulse without a mainsail output: ACKs {count(results)}, want FAILED"
        start = fc.companion.mark()
        fc.user_1(RUDDER, 0)
        ack, _ = fc.companion.wait("COMMAND_ACK", 5, lambda a: a.command == USER_1, start=start)
        assert ack.result == TEMPORARILY_REJECTED, (
            f"rudder only, disarmed: {RESULT_NAMES.get(ack.result, ack.result)}, want TEMPORARILY_REJECTED")
        time.sleep(0.3)
        texts = [t for t in fc.gcs.texts(text_start) if t.startswith("sailmpc:")]
        print(f"missing mainsail: ACKs {count(results)}; STATUSTEXTs {texts}")
        assert texts == ["sailmpc: no SERVOn_FUNCTION 89 (mainsail)"], f"want one STATUSTEXT naming function 89, saw {texts}"
    finally:
        fc.stop()
