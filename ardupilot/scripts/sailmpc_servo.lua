--[[
sailmpc_servo.lua: lets the sailmpc companion computer steer a sailboat's rudder and trim its
mainsail through ArduPilot Rover without taking ArduPilot's outputs away from it.

Why a script: ArduPilot refuses MAV_CMD_DO_SET_SERVO on outputs that have a function assigned
(a stock sailboat has SERVO1_FUNCTION 26 ground steering, SERVO4_FUNCTION 89 mainsail) and obeys
RC_CHANNELS_OVERRIDE only from its ground station's sysid. This script keeps the outputs
assigned and lays the companion's pulses over them for a short hold time only, only while the
vehicle is armed in a mode where the companion sails; when the companion goes quiet, the pilot
changes mode, or a failsafe changes mode or disarms, the outputs are ArduPilot's again within
one hold time (at most 1 s; on a mode change or disarm at once, within one script run, 20 ms).

The contract (the companion side is sailmpc's sender):
  COMMAND_LONG, command MAV_CMD_USER_1 (31010), to the flight controller's sysid, component 1,
  from the companion (its sysid, component 191), normally at 2-10 Hz:
    param1  rudder pulse in us, 800..2200; 0 = leave the rudder to ArduPilot
    param2  mainsail pulse in us, 800..2200; 0 = leave the mainsail to ArduPilot
    param3  hold time in ms: how long the pulses stay without a new command
            (0 = the default 600; clamped to 100..1000)
  The outputs are found by function: SRV_Channels:find_channel(26) (ground steering = rudder)
  and find_channel(89) (mainsail), and set with set_output_pwm_chan_timeout(chan, pwm, hold).
  COMMAND_ACK to the sender, result:
    0 ACCEPTED               armed, in a mode of SAIL_MODES; the pulses are applied
    1 TEMPORARILY_REJECTED   not armed or another mode; nothing applied
    2 DENIED                 a pulse outside 800..2200 and not 0, or a parameter not finite
    4 FAILED                 a pulse given for an output whose function no SERVOn_FUNCTION has
                             (with a STATUSTEXT naming the function, at most every 5 s)
  STATUSTEXT (severity 6 INFO) only on changes: "sailmpc: companion steering" when the
  companion first takes the outputs, "sailmpc: companion released" when its commands stop
  (the hold ran out) or are refused, or the mode or arming state leaves it, after it had them.

Install: copy this one file to the SD card's APM/scripts/. Set SCR_ENABLE 1 (see sailmpc.parm
beside this folder) and reboot. Keep SERVO1_FUNCTION 26 and SERVO4_FUNCTION 89 (or whichever
outputs carry those functions). The script reads COMMAND_LONG and writes COMMAND_ACK with
string.unpack / string.pack itself (two fixed layouts, below), so it needs none of ArduPilot's
MAVLink Lua modules.
]]

-- The Rover modes (Rover/mode.h) in which the companion sails. Everything else, MANUAL, HOLD,
-- RTL, SMART_RTL, LOITER, GUIDED, ... is ArduPilot's alone: the pilot's mode switch and
-- ArduPilot's failsafes (which change mode or disarm) always win.
local SAIL_MODES = {
    [10] = "AUTO",
}

local MAV_CMD_USER_1 = 31010
local OUR_COMPONENT = 1            -- MAV_COMP_ID_AUTOPILOT1

local MAV_RESULT_ACCEPTED = 0
local MAV_RESULT_TEMPORARILY_REJECTED = 1
local MAV_RESULT_DENIED = 2
local MAV_RESULT_FAILED = 4

local SEV_INFO = 6
local PWM_MIN, PWM_MAX = 800, 2200
local HOLD_DEFAULT_MS, HOLD_MIN_MS, HOLD_MAX_MS = 600, 100, 1000
local LOOP_MS = 20
-- Messages buffered for the script between runs, and handled per run at most.
local QUEUE_DEPTH = 10
local MISSING_TEXT_EVERY_MS = 5000

-- The outputs, by SERVOn_FUNCTION; param is the COMMAND_LONG field carrying its pulse.
local OUTPUTS = {
    { name = "rudder", func = 26, param = "param1" },       -- GroundSteering
    { name = "mainsail", func = 89, param = "param2" },     -- Mainsail
}

-- MAVLink message ids (common.xml).
local COMMAND_LONG_ID = 76
local COMMAND_ACK_ID = 77

-- Queue depth 10, one message id. Every run drains the queue.
mavlink:init(QUEUE_DEPTH, 1)
mavlink:register_rx_msgid(COMMAND_LONG_ID)
mavlink:block_command(MAV_CMD_USER_1)

-- State: the companion "has" the outputs from its first accepted command that applied a pulse
-- until the last hold runs out, or a refusal, mode change or disarm.
local steering = false
local hold_until_ms = 0            -- FC time (millis) the last hold runs out
local held = {}                    -- [output index] = { chan = n, pwm = us } currently held
local last_missing_text_ms = {}    -- [function] = millis of the last "not found" text

local function now_ms()
    return millis():tofloat()
end

local function our_sysid()
    return param:get("MAV_SYSID") or param:get("SYSID_THISMAV") or 1
end

local function finite(v)
    return type(v) == "number" and v == v and v ~= math.huge and v ~= -math.huge
end

local function sailing_allowed()
    return arming:is_armed() and SAIL_MODES[vehicle:get_mode()] ~= nil
end

-- Gives every held output back to ArduPilot now (a timeout of 0 clears the override at the
-- next output loop) and says so once.
local function release()
    for i, h in pairs(held) do
        SRV_Channels:set_output_pwm_chan_timeout(h.chan, h.pwm, 0)
        held[i] = nil
    end
    if steering then
        steering = false
        gcs:send_text(SEV_INFO, "sailmpc: companion released")
    end
end

local function handle_user_1(cmd)
    -- 1. Validate everything before touching anything.
    local pulses = {}
    for i, out in ipairs(OUTPUTS) do
        local v = cmd[out.param]
        if not finite(v) then
            return MAV_RESULT_DENIED
        end
        local pwm = math.floor(v + 0.5)
        if pwm ~= 0 and (pwm < PWM_MIN or pwm > PWM_MAX) then
            return MAV_RESULT_DENIED
        end
        pulses[i] = pwm
    end
    local hold = cmd.param3
    if not finite(hold) then
        return MAV_RESULT_DENIED
    end
    hold = math.floor(hold + 0.5)
    if hold == 0 then
        hold = HOLD_DEFAULT_MS
    end
    hold = math.max(HOLD_MIN_MS, math.min(HOLD_MAX_MS, hold))

    -- 2. Every output given a pulse must exist.
    local chans = {}
    for i, out in ipairs(OUTPUTS) do
        if pulses[i] ~= 0 then
            local chan = SRV_Channels:find_channel(out.func)
            if chan == nil then
                local t = now_ms()
                local last = last_missing_text_ms[out.func]
                if last == nil or t - last >= MISSING_TEXT_EVERY_MS then
                    last_missing_text_ms[out.func] = t
                    -- (a STATUSTEXT holds 50 characters)
                    gcs:send_text(SEV_INFO, string.format(
                        "sailmpc: no SERVOn_FUNCTION %d (%s)", out.func, out.name))
                end
                return MAV_RESULT_FAILED
            end
            chans[i] = chan
        end
    end

    -- 3. Only armed, in a mode where the companion sails.
    if not sailing_allowed() then
        release()
        return MAV_RESULT_TEMPORARILY_REJECTED
    end

    -- 4. Apply. A 0 gives that output back to ArduPilot at once.
    local applied = false
    for i, _ in ipairs(OUTPUTS) do
        if pulses[i] ~= 0 then
            SRV_Channels:set_output_pwm_chan_timeout(chans[i], pulses[i], hold)
            held[i] = { chan = chans[i], pwm = pulses[i] }
            applied = true
        elseif held[i] ~= nil then
            SRV_Channels:set_output_pwm_chan_timeout(held[i].chan, held[i].pwm, 0)
            held[i] = nil
        end
    end
    if applied then
        hold_until_ms = now_ms() + hold
        if not steering then
            steering = true
            gcs:send_text(SEV_INFO, "sailmpc: companion steering")
        end
    elseif steering then
        release()
    end
    return MAV_RESULT_ACCEPTED
end

-- The bindings hand over a received message as the bytes of the C struct mavlink_message_t:
-- a 12-byte header (checksum u16, magic, len, incompat_flags, compat_flags, seq, sysid, compid,
-- msgid u24), then the payload as it came off the wire. ArduPilot has checked the frame's CRC
-- before the script sees it. COMMAND_LONG's payload, in MAVLink's wire order (largest fields
-- first): param1..param7 (float), command (u16), target_system, target_component,
-- confirmation (u8): 33 bytes. MAVLink 2 drops trailing zero bytes of a payload, so what `len`
-- leaves out is zero.
local HEADER_LEN = 12
local COMMAND_LONG_LEN = 33
local COMMAND_LONG_LAYOUT = "<fffffffHBBB"

local function decode_command_long(msg)
    if #msg < HEADER_LEN then
        return nil
    end
    local len = string.byte(msg, 4)
    local msgid = string.unpack("<I3", msg, 10)
    if msgid ~= COMMAND_LONG_ID or len > COMMAND_LONG_LEN or #msg < HEADER_LEN + len then
        return nil
    end
    local payload = string.sub(msg, HEADER_LEN + 1, HEADER_LEN + len)
        .. string.rep("\0", COMMAND_LONG_LEN - len)
    local cmd = {}
    cmd.param1, cmd.param2, cmd.param3, cmd.param4, cmd.param5, cmd.param6, cmd.param7,
        cmd.command, cmd.target_system, cmd.target_component =
        string.unpack(COMMAND_LONG_LAYOUT, payload)
    cmd.sysid = string.byte(msg, 8)
    cmd.compid = string.byte(msg, 9)
    return cmd
end

-- COMMAND_ACK's payload in wire order: command (u16), result (u8), then the MAVLink 2
-- extensions progress (u8), result_param2 (i32), target_system, target_component (u8).
-- send_chan frames it (header, sequence, CRC).
local function send_ack(chan, command, result, target_system, target_component)
    local payload = string.pack("<HBBiBB", command, result, 0, 0, target_system, target_component)
    mavlink:send_chan(chan, COMMAND_ACK_ID, payload)
end

local function handle_message(msg, chan)
    -- Every COMMAND_LONG on every link reaches this script (the companion's own stream
    -- requests among them); only MAV_CMD_USER_1 to this vehicle's autopilot is ours.
    local cmd = decode_command_long(msg)
    if cmd == nil or cmd.command ~= MAV_CMD_USER_1 then
        return
    end
    if cmd.target_system ~= our_sysid() or cmd.target_component ~= OUR_COMPONENT then
        return
    end
    local result = handle_user_1(cmd)
    send_ack(chan, MAV_CMD_USER_1, result, cmd.sysid, cmd.compid)
end

local function update()
    -- Drain the queue (a 10 Hz sender never waits behind a backlog), at most its depth per run
    -- so that one run stays within the VM's instruction limit.
    for _ = 1, QUEUE_DEPTH do
        local msg, chan = mavlink:receive_chan()
        if msg == nil then
            break
        end
        handle_message(msg, chan)
    end
    if steering then
        if not sailing_allowed() then
            -- The pilot or a failsafe changed mode or disarmed: ArduPilot's at once.
            release()
        elseif now_ms() >= hold_until_ms then
            -- The companion went quiet: set_output_pwm_chan_timeout has run out by now.
            held = {}
            release()
        end
    end
    return update, LOOP_MS
end

-- A Lua error must not leave the script dead without a word: report it and carry on (the
-- holds run out on their own meanwhile).
local function protected_update()
    local ok, fn_or_err, period = pcall(update)
    if not ok then
        gcs:send_text(3, "sailmpc: script error: " .. tostring(fn_or_err))
        return protected_update, 1000
    end
    return protected_update, period
end

gcs:send_text(SEV_INFO, "sailmpc: servo script running")
return protected_update, LOOP_MS
