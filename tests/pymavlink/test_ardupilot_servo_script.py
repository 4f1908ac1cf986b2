"""ardupilot/scripts/sailmpc_servo.lua on ArduPilot Rover's real SITL firmware (a sailboat,
SERVO1_FUNCTION 26 ground steering, SERVO4_FUNCTION 89 mainsail): the companion (system 1,
component 191, on SERIAL1) sends MAV_CMD_USER_1 (rudder us, sail us, hold ms) and the script
lays the pulses over ArduPilot's outputs only while armed in AUTO, refuses them otherwise, and
ArduPilot has its outputs back within 1 s of the FC's clock when the companion goes quiet or the
ground station changes mode. Times are the FC's (SERVO_OUTPUT_RAW.time_usec): the firmware runs
at a speed-up. The tests share one firmware run (module fixture) and each sets the state it
needs, in file order: disarmed, armed in HOLD, then AUTO with a mission.
"""

import threading
import time

from pymavlink import mavutil

from ardupilot_fc import AUTO, HOLD

M = mavutil.mavlink
USER_1 = 31010
RUDDER, SAIL = 1234, 1777
ACCEPTED, TEMPORARILY_REJECTED, DENIED, FAILED = 0, 1, 2, 4
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED"}
MISSION = [(36.0700, 120.3700), (36.0700, 120.3760), (36.0664, 120.3760)]


def is_commanded(s):
    return s.servo1_raw == RUDDER or s.servo4_raw == SAIL


def outputs(s):
    return f"servo1_raw {s.servo1_raw}, servo4_raw {s.servo4_raw} at FC {s.time_usec / 1e6:.3f} s"


class Sender:
    """The companion: MAV_CMD_USER_1 every `period_ms` of the FC's clock from a thread, recording
    for each send the FC time of the latest SERVO_OUTPUT_RAW received before it (a lower bound of
    when the FC got it)."""

    def __init__(self, fc, rudder=RUDDER, sail=SAIL, hold_ms=0, period_ms=200):
        self.fc, self.rudder, self.sail, self.hold_ms = fc, rudder, sail, hold_ms
        self.period_us = period_ms * 1000
        self.sent_fc_us = []
        self.ack_start = fc.companion.mark()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    def _run(self):
        last = None
        while not self._stop.is_set():
            now = self.fc.fc_time_us()
            if last is None or now - last >= self.period_us:
                self.fc.user_1(self.rudder, self.sail, self.hold_ms)
                self.sent_fc_us.append(now)
                last = now
            self._stop.wait(0.005)

    def stop(self):
        self._stop.set()
        self.thread.join(timeout=2)

    def acks(self, start=None):
        return [a for a in self.fc.companion.since(self.ack_start if start is None else start, "COMMAND_ACK")
                if a.command == USER_1]

    def results(self, start=None):
        return [a.result for a in self.acks(start)]


def count(results):
    return {RESULT_NAMES.get(r, r): results.count(r) for r in sorted(set(results))}


def wait_fc(fc, seconds, timeout=30.0):
    """Waits `seconds` of the FC's clock (bounded in wall time)."""
    t0 = fc.fc_time_us()
    fc.servo(timeout, cond=lambda s: s.time_usec - t0 >= seconds * 1e6)


def ensure_armed(fc, mode):
    if not fc.armed():
        took = fc.wait_armable_and_arm()
        print(f"armed after {took:.1f} s wall of retries")
    if fc.mode() != mode:
        fc.set_mode(mode)


def ensure_auto(fc):
    ensure_armed(fc, HOLD)
    if fc.mode() != AUTO:
        result = fc.upload_mission(MISSION)
        assert result == M.MAV_MISSION_ACCEPTED, f"mission upload: MISSION_ACK type {result}"
        fc.set_mode(AUTO)


def check_refused_and_not_applied(fc, state):
    servo_start = fc.gcs.mark()
    with Sender(fc) as sender:
        wait_fc(fc, 2.0)
    time.sleep(0.2)  # the last ACKs
    results = sender.results()
    print(f"{state}: {len(sender.sent_fc_us)} sent, ACKs {count(results)}")
    assert results, f"{state}: no COMMAND_ACK for MAV_CMD_USER_1 ({len(sender.sent_fc_us)} sent)"
    assert set(results) == {TEMPORARILY_REJECTED}, f"{state}: USER_1 ACKs {count(results)}, want all TEMPORARILY_REJECTED"
    applied = [s for s in fc.gcs.since(servo_start, "SERVO_OUTPUT_RAW") if is_commanded(s)]
    assert not applied, f"{state}: SERVO_OUTPUT_RAW showed the commanded values: {outputs(applied[0])}"


def test_refused_when_disarmed_or_in_hold(ardupilot_fc):
    fc = ardupilot_fc
    assert not fc.armed(), "the FC should start disarmed"
    check_refused_and_not_applied(fc, "disarmed")
    ensure_armed(fc, HOLD)
    check_refused_and_not_applied(fc, "armed in HOLD")


def test_out_of_range_or_not_finite_pulse_is_denied(ardupilot_fc):
    fc = ardupilot_fc
    for rudder, sail, hold in [(5000, SAIL, 0), (RUDDER, 5000, 0), (700, 0, 0), (float("nan"), SAIL, 0),
                               (RUDDER, float("inf"), 0)]:
        start = fc.companion.mark()
        fc.user_1(rudder, sail, hold)
        ack, _ = fc.companion.wait("COMMAND_ACK", 5, lambda a: a.command == USER_1, start=start,
                                   what=f"COMMAND_ACK for USER_1 ({rudder}, {sail})")
        assert ack.result == DENIED, (
            f"USER_1 rudder {rudder} sail {sail}: result {RESULT_NAMES.get(ack.result, ack.result)}, want DENIED")
        assert (ack.target_system, ack.target_component) == (1, 191), (
            f"ACK addressed to {ack.target_system}/{ack.target_component}, want the companion 1/191")


def test_do_set_servo_on_assigned_outputs_is_refused(ardupilot_fc):
    fc = ardupilot_fc
    for chan in (1, 4):
        start = fc.gcs.mark()
        ack = fc.command(fc.gcs, M.MAV_CMD_DO_SET_SERVO, chan, 1500)
        assert ack.result == M.MAV_RESULT_FAILED, (
            f"DO_SET_SERVO channel {chan}: result {RESULT_NAMES.get(ack.result, ack.result)}, want FAILED")
        want = f"ServoRelayEvent: Channel {chan} is already in use"
        m, _ = fc.gcs.wait("STATUSTEXT", 5, lambda t: t.text == want, start=start, fail=False)
        assert m is not None, f"no STATUSTEXT {want!r}; saw {fc.gcs.texts(start)}"


def test_accepted_in_auto_then_handed_back_when_quiet(ardupilot_fc):
    fc = ardupilot_fc
    ensure_auto(fc)
    text_start = fc.gcs.mark()
    with Sender(fc) as sender:
        # the first ACCEPTED, then 3 s of the FC's clock at 5 Hz
        fc.companion.wait("COMMAND_ACK", 5, lambda a: a.command == USER_1 and a.result == ACCEPTED,
                          start=sender.ack_start, what="an ACCEPTED USER_1 in AUTO")
        servo_start = fc.gcs.mark()
        wait_fc(fc, 3.0)
    last_sent_us = sender.sent_fc_us[-1]
    time.sleep(0.1)
    results = sender.results()
    sent_span = (sender.sent_fc_us[-1] - sender.sent_fc_us[0]) / 1e6
    print(f"AUTO: {len(sender.sent_fc_us)} sent over {sent_span:.2f} s FC, ACKs {count(results)}")
    assert results and set(results) == {ACCEPTED}, f"AUTO: USER_1 ACKs {count(results)}, want all ACCEPTED"
    assert len(results) >= len(sender.sent_fc_us) - 1, f"{len(results)} ACKs for {len(sender.sent_fc_us)} sent"
    during = [s for s in fc.gcs.since(servo_start, "SERVO_OUTPUT_RAW") if s.time_usec <= last_sent_us]
    assert len(during) >= 20, f"only {len(during)} SERVO_OUTPUT_RAW while sending"
    wrong = [s for s in during if (s.servo1_raw, s.servo4_raw) != (RUDDER, SAIL)]
    assert not wrong, f"while sending: {outputs(wrong[0])}, want {RUDDER}/{SAIL} ({len(wrong)} of {len(during)})"
    m, _ = fc.gcs.wait("STATUSTEXT", 2, lambda t: t.text == "sailmpc: companion steering", start=text_start,
                       fail=False)
    assert m is not None, f"no STATUSTEXT 'sailmpc: companion steering'; saw {fc.gcs.texts(text_start)}"

    # Quiet: ArduPilot's own outputs again within 1 s of the FC's clock.
    free = fc.servo(10, start=servo_start, cond=lambda s: s.time_usec > last_sent_us and not is_commanded(s))
    handback = (free.time_usec - last_sent_us) / 1e6
    print(f"hand-back after the last command: {handback:.3f} s FC clock (hold 600 ms); then {outputs(free)}")
    assert handback <= 1.0, f"outputs still commanded {handback:.3f} s (FC) after the last command"
    m, _ = fc.gcs.wait("STATUSTEXT", 5, lambda t: t.text == "sailmpc: companion released", start=text_start,
                       fail=False)
    assert m is not None, f"no STATUSTEXT 'sailmpc: companion released'; saw {fc.gcs.texts(text_start)}"
    later = [s for s in fc.gcs.since(servo_start, "SERVO_OUTPUT_RAW") if s.time_usec >= free.time_usec]
    back = [s for s in later if is_commanded(s)]
    assert not back, f"commanded values came back after the hand-back: {outputs(back[0])}"
    steering = [t for t in fc.gcs.texts(text_start) if t == "sailmpc: companion steering"]
    assert len(steering) == 1, f"'companion steering' {len(steering)} times, want once: {fc.gcs.texts(text_start)}"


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
