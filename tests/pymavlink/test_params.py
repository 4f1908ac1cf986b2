"""The parameter protocol with pymavlink: PARAM_REQUEST_LIST delivers every parameter of
`sailmpc params list` once, with consistent param_index and param_count; PARAM_SET is
echoed by PARAM_VALUE and persists in the state folder across a restart of `sim`; a value
out of range is refused (not clamped) and answered with the old value and a warning."""

import time

from pymavlink import mavutil

from conftest import cli_param_names as cli_names, expect, recv

M = mavutil.mavlink


def read_param(conn, name, timeout=5):
    conn.mav.param_request_read_send(1, 1, name.encode(), -1)
    return expect(conn, "PARAM_VALUE", timeout, lambda m: m.param_id == name, f"PARAM_VALUE {name}")


def set_param(conn, name, value, ptype):
    conn.mav.param_set_send(1, 1, name.encode(), value, ptype)
    return expect(conn, "PARAM_VALUE", 5, lambda m: m.param_id == name, f"echo of {name}")


def test_the_full_list_arrives_with_consistent_indices(sim):
    _, conn = sim
    names = cli_names()
    assert len(names) > 20
    conn.mav.param_request_list_send(1, 1)
    seen = {}
    counts = set()
    started = time.monotonic()
    while len(seen) < len(names):
        m = recv(conn, "PARAM_VALUE", 5)
        assert m is not None, f"list stalled at {len(seen)} of {len(names)}: missing {set(names) - set(seen.values())}"
        counts.add(m.param_count)
        assert m.param_index not in seen or seen[m.param_index] == m.param_id, "index reused"
        seen[m.param_index] = m.param_id
    took = time.monotonic() - started
    assert counts == {len(names)}, counts
    assert sorted(seen) == list(range(len(names)))
    assert sorted(seen.values()) == sorted(names)
    # The list is paced (DESIGN: about 100 values a second), not one burst.
    assert took > 0.1, f"{len(names)} values in {took:.3f} s"
    print(f"{len(names)} parameters in {took:.2f} s")


def test_a_set_is_echoed_and_survives_a_restart(start_sim, tmp_path):
    state = tmp_path / "kept-state"
    first = start_sim(state_dir=state)
    conn = first.connect()
    before = read_param(conn, "MPC_QY_ROLL")
    assert before.param_value == 0.0 and before.param_type == M.MAV_PARAM_TYPE_REAL32
    echo = set_param(conn, "MPC_QY_ROLL", 4.5, M.MAV_PARAM_TYPE_REAL32)
    assert echo.param_value == 4.5
    assert echo.param_index == before.param_index and echo.param_count == before.param_count
    echo = set_param(conn, "MPC_N", 12, M.MAV_PARAM_TYPE_INT32)
    assert echo.param_value == 12 and echo.param_type == M.MAV_PARAM_TYPE_INT32
    first.stop()

    second = start_sim(state_dir=state)
    conn = second.connect()
    assert read_param(conn, "MPC_QY_ROLL").param_value == 4.5
    assert read_param(conn, "MPC_N").param_value == 12
    # A fresh state folder has the defaults: the values came from the state folder.
    third = start_sim(state_dir=tmp_path / "fresh-state")
    assert read_param(third.connect(), "MPC_QY_ROLL").param_value == 0.0


def test_out_of_range_is_refused_with_the_old_value(sim):
    _, conn = sim
    assert read_param(conn, "MPC_N").param_value == 10
    echo = set_param(conn, "MPC_N", 100, M.MAV_PARAM_TYPE_INT32)
    assert echo.param_value == 10, "refused, not clamped to 40"
    warn = expect(conn, "STATUSTEXT", 5, lambda t: "MPC_N" in t.text, "a warning naming MPC_N")
    assert warn.severity <= M.MAV_SEVERITY_WARNING
    echo = set_param(conn, "MPC_N", 1, M.MAV_PARAM_TYPE_INT32)
    assert echo.param_value == 10, "below the range of 2..40"
    assert read_param(conn, "MPC_N").param_value == 10
    # The edge of the range is accepted.
    assert set_param(conn, "MPC_N", 40, M.MAV_PARAM_TYPE_INT32).param_value == 40
