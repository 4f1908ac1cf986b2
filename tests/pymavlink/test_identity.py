"""What a ground station learns from the first HEARTBEAT: the vehicle is system 1 component 1,
a surface boat flying ArduPilot, so pymavlink's `mode_mapping()` gives ArduPilot Rover's mode
table, and the mode numbers the companion reports and accepts are Rover's."""

from pymavlink import mavutil

from conftest import command, expect


def test_heartbeat_says_ardupilot_boat_component_1(sim):
    _, conn = sim
    hb = expect(conn, "HEARTBEAT", 5, lambda m: m.get_srcSystem() == 1 and m.get_srcComponent() == 1)
    assert hb.type == mavutil.mavlink.MAV_TYPE_SURFACE_BOAT
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.mavlink_version == 3
    # Starts disarmed in HOLD, with the custom mode flag set.
    assert hb.custom_mode == 4
    assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert conn.flightmode == "HOLD"


def test_the_companion_is_component_191_behind_the_flight_controller(sim):
    """The topology of a real boat: the flight controller (1/1) routes the companion's
    HEARTBEAT to the ground station, an onboard controller that is not an autopilot."""
    _, conn = sim
    hb = expect(conn, "HEARTBEAT", 10, lambda m: m.get_srcSystem() == 1 and m.get_srcComponent() == 191)
    assert hb.type == mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_INVALID


def test_mode_mapping_is_rovers_and_set_mode_uses_it(sim):
    _, conn = sim
    modes = conn.mode_mapping()
    assert modes is not None, "pymavlink did not recognise the vehicle type"
    for name, number in dict(MANUAL=0, HOLD=4, LOITER=5, AUTO=10, RTL=11, GUIDED=15).items():
        assert modes[name] == number, name
    # Copter's table would have STABILIZE and ALT_HOLD; this is Rover's.
    assert "STABILIZE" not in modes and "STEERING" in modes

    # pymavlink's set_mode sends DO_SET_MODE with the number from that table.
    conn.set_mode("LOITER")
    ack = expect(conn, "COMMAND_ACK", 5, lambda a: a.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE)
    assert ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    expect(conn, "HEARTBEAT", 5, lambda h: h.custom_mode == 5, "HEARTBEAT in LOITER")
    assert conn.flightmode == "LOITER"
    # A Rover mode the companion does not fly is refused, and the mode stays.
    assert command(conn, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, modes["ACRO"]) == (
        mavutil.mavlink.MAV_RESULT_DENIED
    )
    expect(conn, "HEARTBEAT", 5, lambda h: h.custom_mode == 5, "HEARTBEAT still in LOITER")
