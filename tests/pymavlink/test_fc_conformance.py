"""The flight controller's side of the sailmpc contract, run against both flight controllers the
project knows: ArduPilot Rover's real SITL sailboat with ardupilot/scripts/sailmpc_servo.lua
(`ardupilot_fc.FC`) and `sailmpc sim`'s flight controller (`emulator_fc.EmulatorFC`). Where
the emulator stands in for ArduPilot the same test must pass on both; an emulator that accepts
what ArduPilot refuses is a bug of the emulator.

The contract: the companion (system 1, component 191) sends MAV_CMD_USER_1 (param1 rudder us,
param2 sail us, param3 hold ms); the flight controller lays the pulses over its GroundSteering
(SERVO1) and MainSail (SERVO4) outputs while it lets the companion steer (ArduPilot: armed in
AUTO), refuses bad pulses, says `sailmpc: companion steering` / `sailmpc: companion released`,
and has its own outputs back within 1 s of its clock when the companion goes quiet; outputs a
function drives are refused to DO_SET_SERVO; RC_CHANNELS_OVERRIDE is taken from the ground
station (SYSID_MYGCS) only; NAMED_VALUE_FLOAT has no message interval; without a wind speed
sensor WIND's speed is 0.

`flight_controller` is one module-scoped FC per kind (pytest runs every test on the first, then
on the second); each test puts it in the state it needs (`engage()`, `disengage(state)`,
`pilot_steers()`). Times are the FC's (SERVO_OUTPUT_RAW.time_usec, 20 Hz of its clock): both run
at a speed-up. The helpers here (Sender, wait_fc, ...) are also used by
test_ardupilot_servo_script.py, which keeps the ArduPilot-only tests (mode change while sending,
hold time = param3, missing output function).
"""

import math
import threading
import time

import pytest
from pymavlink import mavutil

from ardupilot_fc import FC
from emulator_fc import EmulatorFC

M = mavutil.mavlink
USER_1 = 31010
RUDDER, SAIL = 1234, 1777
ACCEPTED, TEMPORARILY_REJECTED, DENIED, FAILED = 0, 1, 2, 4
RESULT_NAMES = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
                5: "IN_PROGRESS", 6: "CANCELLED"}


def name(result):
    return RESULT_NAMES.get(result, result)


def is_commanded(s):
    return s.servo1_raw == RUDDER or s.servo4_raw == SAIL


def outputs(s):
    return f"servo1_raw {s.servo1_raw}, servo4_raw {s.servo4_raw} at FC {s.time_usec / 1e6:.3f} s"


def count(results):
    return {RESULT_NAMES.get(r, r): results.count(r) for r in sorted(set(results))}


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


def wait_fc(fc, seconds, timeout=30.0):
    """Waits `seconds` of the FC's clock (bounded in wall time)."""
    t0 = fc.fc_time_us()
    fc.servo(timeout, cond=lambda s: s.time_usec - t0 >= seconds * 1e6)


def quiet(fc):
    """Lets any hold of an earlier test run out (the longest hold is 1 s of the FC's clock)."""
    wait_fc(fc, 1.2)


def check_refused_and_not_applied(fc, state):
    servo_start = fc.gcs.mark()
    with Sender(fc) as sender:
        wait_fc(fc, 2.0)
    time.sleep(0.2)  # the last ACKs
    results = sender.results()
    print(f"{fc.kind}, {state}: {len(sender.sent_fc_us)} sent, ACKs {count(results)}")
    assert results, f"{state}: no COMMAND_ACK for MAV_CMD_USER_1 ({len(sender.sent_fc_us)} sent)"
    assert set(results) == {TEMPORARILY_REJECTED}, f"{state}: USER_1 ACKs {count(results)}, want all TEMPORARILY_REJECTED"
    applied = [s for s in fc.gcs.since(servo_start, "SERVO_OUTPUT_RAW") if is_commanded(s)]
    assert not applied, f"{state}: SERVO_OUTPUT_RAW showed the commanded values: {outputs(applied[0])}"


@pytest.fixture(scope="module", params=["ardupilot", "emulator"])
def flight_controller(request):
    """A running flight controller of each kind, with the ground station (255/190) and the
    companion (1/191) connected (module scope per kind: ArduPilot boots and arms in seconds)."""
    fc = FC() if request.param == "ardupilot" else EmulatorFC()
    try:
        assert not fc.armed(), f"{fc.kind}: the FC should start disarmed"
        yield fc
    finally:
        fc.stop()


def test_user_1_refused_when_disarmed_or_in_hold(flight_controller):
    """Disarmed, then armed in HOLD: every USER_1 TEMPORARILY_REJECTED, nothing applied."""
    fc = flight_controller
    quiet(fc)
    for state in ("disarmed", "armed in HOLD"):
        fc.disengage(state)
        armed = fc.armed()
        assert armed == (state != "disarmed"), f"{fc.kind}: HEARTBEAT says armed={armed} when {state}"
        check_refused_and_not_applied(fc, state)


def test_do_set_servo_on_assigned_outputs_is_refused(flight_controller):
    fc = flight_controller
    for chan in (1, 4):
        start = fc.gcs.mark()
        ack = fc.command(fc.gcs, M.MAV_CMD_DO_SET_SERVO, chan, 1500)
        assert ack.result == FAILED, f"{fc.kind}: DO_SET_SERVO channel {chan}: result {name(ack.result)}, want FAILED"
        want = f"ServoRelayEvent: Channel {chan} is already in use"
        m, _ = fc.gcs.wait("STATUSTEXT", 5, lambda t: t.text == want, start=start, fail=False)
        assert m is not None, f"{fc.kind}: no STATUSTEXT {want!r} after DO_SET_SERVO {chan}; saw {fc.gcs.texts(start)}"


def test_out_of_range_or_not_finite_pulse_is_denied(flight_controller):
    fc = flight_controller
    for rudder, sail, hold in [(5000, SAIL, 0), (RUDDER, 5000, 0), (700, 0, 0), (float("nan"), SAIL, 0),
                               (RUDDER, float("inf"), 0)]:
        start = fc.companion.mark()
        fc.user_1(rudder, sail, hold)
        ack, _ = fc.companion.wait("COMMAND_ACK", 5, lambda a: a.command == USER_1, start=start,
                                   what=f"COMMAND_ACK for USER_1 ({rudder}, {sail})")
        assert ack.result == DENIED, (
            f"{fc.kind}: USER_1 rudder {rudder} sail {sail}: result {name(ack.result)}, want DENIED")
        assert (ack.target_system, ack.target_component) == (1, 191), (
            f"{fc.kind}: ACK addressed to {ack.target_system}/{ack.target_component}, want the companion 1/191")


@pytest.mark.parametrize("interval_us", [500000, 0, -1])
def test_no_message_interval_for_named_value_float(flight_controller, interval_us):
    """SET_MESSAGE_INTERVAL for NAMED_VALUE_FLOAT (251), at 2 Hz, "default" (0) or "disabled"
    (-1): ArduPilot has no ap_message for it and answers DENIED with a STATUSTEXT saying so,
    whatever the interval (measured on the SITL firmware); the emulator must answer the same."""
    fc = flight_controller
    start = fc.gcs.mark()
    ack = fc.command(fc.gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, 251, interval_us)
    want = "No ap_message for mavlink id (251)"
    m, _ = fc.gcs.wait("STATUSTEXT", 2, lambda t: t.text == want, start=start, fail=False)
    print(f"{fc.kind}: SET_MESSAGE_INTERVAL 251 {interval_us} us: {name(ack.result)}; "
          f"STATUSTEXTs {fc.gcs.texts(start)}")
    assert m is not None, f"{fc.kind}: no STATUSTEXT {want!r} (interval {interval_us}); saw {fc.gcs.texts(start)}"
    assert ack.result == DENIED, (
        f"{fc.kind}: SET_MESSAGE_INTERVAL 251 {interval_us} us: result {name(ack.result)}, want DENIED")


def test_rc_override_from_the_companion_moves_nothing(flight_controller):
    """RC_CHANNELS_OVERRIDE from system 1 (the companion's, not SYSID_MYGCS 255) changes no
    output, in a state where the same override from the ground station does move SERVO1
    (ArduPilot: armed in MANUAL, where RC input drives the outputs; the emulator takes overrides
    as the outputs' command at any time), so the check is not passed by an override nobody would
    have obeyed anyway."""
    fc = flight_controller
    quiet(fc)
    fc.pilot_steers()
    ignore = 65535  # UINT16_MAX: leave the channel alone

    def override(link, chan1, chan4):
        link.send("rc_channels_override_send", 1, 1, chan1, ignore, ignore, chan4, ignore, ignore, ignore, ignore)

    def send_for(link, chan1, chan4, seconds):
        t0 = fc.fc_time_us()
        while fc.fc_time_us() - t0 < seconds * 1e6:
            override(link, chan1, chan4)
            fc.servo(5)  # paced by the FC's clock: about 20 Hz of it
            fc.servo(5)

    # Settled: two successive readings alike.
    s0 = fc.servo(5)
    base = fc.servo(5, cond=lambda s: (s.servo1_raw, s.servo4_raw) == (s0.servo1_raw, s0.servo4_raw))
    baseline = (base.servo1_raw, base.servo4_raw)
    start = fc.gcs.mark()
    send_for(fc.companion, 1900, 1100, 2.0)
    seen = fc.gcs.since(start, "SERVO_OUTPUT_RAW")
    moved = [s for s in seen if abs(s.servo1_raw - baseline[0]) > 10 or abs(s.servo4_raw - baseline[1]) > 10]
    print(f"{fc.kind}: baseline servo1/servo4 {baseline}; override from 1/191: {len(seen)} SERVO_OUTPUT_RAW, "
          f"{len(moved)} moved")
    assert len(seen) >= 20, f"{fc.kind}: only {len(seen)} SERVO_OUTPUT_RAW in 2 s of the FC's clock"
    assert not moved, (f"{fc.kind}: RC_CHANNELS_OVERRIDE from system 1 moved the outputs from {baseline}: "
                       f"{outputs(moved[0])}")

    # The control: the same override from the ground station moves SERVO1.
    start = fc.gcs.mark()
    try:
        send_for(fc.gcs, 1900, ignore, 1.0)
        s = fc.servo(5, start=start, cond=lambda s: abs(s.servo1_raw - baseline[0]) > 100)
        print(f"{fc.kind}: override from the ground station: {outputs(s)}")
    except AssertionError:
        last = fc.gcs.last.get("SERVO_OUTPUT_RAW")
        raise AssertionError(f"{fc.kind}: RC_CHANNELS_OVERRIDE chan1 1900 from the ground station did not move "
                             f"SERVO1 from {baseline[0]} either (last {outputs(last)}): the check above "
                             "proves nothing in this state") from None
    finally:
        send_for(fc.gcs, 1500, ignore, 0.3)  # centred again (ArduPilot then times the override out)


def test_accepted_when_engaged_then_handed_back_when_quiet(flight_controller):
    """Engaged, USER_1 at 5 Hz: all ACCEPTED, SERVO1/SERVO4 show the pulses, `companion
    steering` once; quiet: the FC's own outputs within 1 s of its clock, `companion released`,
    and the pulses do not come back."""
    fc = flight_controller
    fc.engage()
    quiet(fc)
    text_start = fc.gcs.mark()
    with Sender(fc) as sender:
        # the first ACCEPTED, then 3 s of the FC's clock at 5 Hz
        fc.companion.wait("COMMAND_ACK", 5, lambda a: a.command == USER_1 and a.result == ACCEPTED,
                          start=sender.ack_start, what=f"an ACCEPTED USER_1 on the {fc.kind}, engaged")
        servo_start = fc.gcs.mark()
        wait_fc(fc, 3.0)
    last_sent_us = sender.sent_fc_us[-1]
    time.sleep(0.1)
    results = sender.results()
    sent_span = (sender.sent_fc_us[-1] - sender.sent_fc_us[0]) / 1e6
    print(f"{fc.kind}, engaged: {len(sender.sent_fc_us)} sent over {sent_span:.2f} s FC, ACKs {count(results)}")
    assert results and set(results) == {ACCEPTED}, f"{fc.kind}, engaged: USER_1 ACKs {count(results)}, want all ACCEPTED"
    assert len(results) >= len(sender.sent_fc_us) - 1, f"{fc.kind}: {len(results)} ACKs for {len(sender.sent_fc_us)} sent"
    during = [s for s in fc.gcs.since(servo_start, "SERVO_OUTPUT_RAW") if s.time_usec <= last_sent_us]
    assert len(during) >= 20, f"{fc.kind}: only {len(during)} SERVO_OUTPUT_RAW while sending"
    wrong = [s for s in during if (s.servo1_raw, s.servo4_raw) != (RUDDER, SAIL)]
    assert not wrong, (f"{fc.kind}, while sending: {outputs(wrong[0])}, want {RUDDER}/{SAIL} "
                       f"({len(wrong)} of {len(during)})")
    m, _ = fc.gcs.wait("STATUSTEXT", 2, lambda t: t.text == "sailmpc: companion steering", start=text_start,
                       fail=False)
    assert m is not None, f"{fc.kind}: no STATUSTEXT 'sailmpc: companion steering'; saw {fc.gcs.texts(text_start)}"

    # Quiet: the FC's own outputs again within 1 s of its clock.
    free = fc.servo(10, start=servo_start, cond=lambda s: s.time_usec > last_sent_us and not is_commanded(s))
    handback = (free.time_usec - last_sent_us) / 1e6
    print(f"{fc.kind}: hand-back after the last command: {handback:.3f} s FC clock (hold 600 ms); then {outputs(free)}")
    assert handback <= 1.0, f"{fc.kind}: outputs still commanded {handback:.3f} s (FC) after the last command"
    m, _ = fc.gcs.wait("STATUSTEXT", 5, lambda t: t.text == "sailmpc: companion released", start=text_start,
                       fail=False)
    assert m is not None, f"{fc.kind}: no STATUSTEXT 'sailmpc: companion released'; saw {fc.gcs.texts(text_start)}"
    wait_fc(fc, 1.0)
    later = [s for s in fc.gcs.since(servo_start, "SERVO_OUTPUT_RAW") if s.time_usec >= free.time_usec]
    back = [s for s in later if is_commanded(s)]
    assert not back, f"{fc.kind}: commanded values came back after the hand-back: {outputs(back[0])}"
    steering = [t for t in fc.gcs.texts(text_start) if t == "sailmpc: companion steering"]
    assert len(steering) == 1, (f"{fc.kind}: 'companion steering' {len(steering)} times, want once: "
                                f"{fc.gcs.texts(text_start)}")


def wind_sample(fc, timeout=10.0):
    """The next WIND and the AppWndSpd / AppWndDir NAMED_VALUE_FLOATs that follow it."""
    w, i = fc.gcs.wait("WIND", timeout, what=f"WIND from the {fc.kind}")
    got = {}
    deadline = time.monotonic() + timeout
    while len(got) < 2 and time.monotonic() < deadline:
        m, j = fc.gcs.wait("NAMED_VALUE_FLOAT", max(0.1, deadline - time.monotonic()), start=i + 1, fail=False)
        if m is None:
            break
        i = j
        if m.name in ("AppWndSpd", "AppWndDir"):
            got.setdefault(m.name, m.value)
    assert set(got) == {"AppWndSpd", "AppWndDir"}, (
        f"{fc.kind}: after WIND (speed {w.speed}, from {w.direction}) NAMED_VALUE_FLOATs {sorted(got)}, "
        "want AppWndSpd and AppWndDir beside it")
    return w, got


# ArduPilot's WIND speed with a speed sensor starts at 0 after boot and passes 1 m/s about 7 s
# (its clock) later, 2.4 m/s after 10 s (measured): "0 without a sensor" is only told apart from
# "not yet" after that.
WIND_SETTLED_S = 15.0


def test_wind_speed_is_0_without_a_wind_speed_sensor(flight_controller):
    """With a wind speed sensor WIND says the wind's speed (3 m/s on both); without one
    (ArduPilot: WNDVN_SPEED_TYPE 0, the emulator: `wind_speed_sensor = false`, each a second FC)
    WIND's speed is 0 on every WIND up to WIND_SETTLED_S of its clock after boot, and
    NAMED_VALUE_FLOAT AppWndSpd and AppWndDir still come beside it."""
    fc = flight_controller
    fc.set_interval(fc.gcs, M.MAVLINK_MSG_ID_WIND, 2)
    w, _ = fc.gcs.wait("WIND", 20, lambda w: w.speed > 1.0, fail=False)
    last = fc.gcs.last.get("WIND")
    assert w is not None, (f"{fc.kind} with a wind speed sensor: WIND speed {last and last.speed} at FC "
                           f"{fc.fc_time_us() / 1e6:.1f} s, want the wind's (3 m/s)")
    w, app = wind_sample(fc)
    print(f"{fc.kind} with a speed sensor: WIND {w.speed:.2f} m/s from {w.direction:.1f}; {app}")

    vane_only = fc.variant(wind_speed_sensor=False)
    try:
        start = vane_only.gcs.mark()
        vane_only.set_interval(vane_only.gcs, M.MAVLINK_MSG_ID_WIND, 2)
        vane_only.servo(30, cond=lambda s: s.time_usec >= WIND_SETTLED_S * 1e6)
        w, app = wind_sample(vane_only)
        winds = vane_only.gcs.since(start, "WIND")
        print(f"{fc.kind} without: {len(winds)} WIND up to FC {vane_only.fc_time_us() / 1e6:.1f} s, "
              f"speeds {sorted({x.speed for x in winds})}, directions {sorted({round(x.direction, 1) for x in winds})[:5]}...; "
              f"last beside it {app}")
        assert len(winds) >= 10, f"{fc.kind} without a wind speed sensor: only {len(winds)} WIND in {WIND_SETTLED_S} s"
        fast = [x for x in winds if x.speed != 0]
        assert not fast, (f"{fc.kind} without a wind speed sensor: WIND speed {fast[0].speed} "
                          f"({len(fast)} of {len(winds)} WIND not 0), want 0")
        assert all(math.isfinite(v) for v in app.values()), f"{fc.kind}: apparent wind {app}"
    finally:
        vane_only.stop()
