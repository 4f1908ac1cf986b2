//! MAVLink routing between the emulated flight controller's two links, the ground stations'
//! and the companion's, as ArduPilot's `MAVLink_routing::check_and_forward` does it between
//! its serial ports: a message for this vehicle alone is handled and not passed on; a
//! broadcast (no target, or target system 0) is handled and passed to the other link; a
//! message for another component of this system (the companion, 191) or another system is
//! passed on, and handled here too when it names component 0 of this system. So a ground
//! station reaches the companion's parameters as component 191 through the flight controller,
//! and sees the companion's HEARTBEAT and STATUSTEXTs.
//! Pure: the loop asks, per message, what to do with it.

use crate::protocol::Address;

/// What to do with one inbound message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Routing {
    /// Handle it here (the flight controller's own services).
    pub handle: bool,
    /// Pass it to the other link.
    pub forward: bool,
}

/// The routing of a message with `target` (system, component; None: it has no target
/// fields) arriving at a flight controller whose address is `own`.
pub fn route(own: Address, target: Option<(u8, Option<u8>)>) -> Routing {
    match target {
        None | Some((0, _)) => Routing {
            handle: true,
            forward: true,
        },
        Some((system, _)) if system != own.0 => Routing {
            handle: false,
            forward: true,
        },
        Some((_, None | Some(0))) => Routing {
            handle: true,
            forward: true,
        },
        Some((_, Some(component))) if component == own.1 => Routing {
            handle: true,
            forward: false,
        },
        Some(_) => Routing {
            handle: false,
            forward: true,
        },
    }
}

/// The target of `msg`: its target_system and, when it has one, target_component.
pub fn target_of(msg: &mavlink::dialects::ardupilotmega::MavMessage) -> Option<(u8, Option<u8>)> {
    use mavlink::Message;
    msg.target_system_id()
        .map(|s| (s, msg.target_component_id()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        MavMessage, HEARTBEAT_DATA, PARAM_REQUEST_LIST_DATA, STATUSTEXT_DATA,
    };

    const FC: Address = (1, 1);

    fn r(handle: bool, forward: bool) -> Routing {
        Routing { handle, forward }
    }

    #[test]
    fn as_ardupilot_routes_between_its_links() {
        assert_eq!(route(FC, None), r(true, true), "no target: broadcast");
        assert_eq!(route(FC, Some((0, Some(0)))), r(true, true), "system 0");
        assert_eq!(
            route(FC, Some((1, Some(1)))),
            r(true, false),
            "for the FC alone"
        );
        assert_eq!(
            route(FC, Some((1, Some(0)))),
            r(true, true),
            "every component of 1"
        );
        assert_eq!(
            route(FC, Some((1, Some(191)))),
            r(false, true),
            "the companion"
        );
        assert_eq!(
            route(FC, Some((255, Some(190)))),
            r(false, true),
            "the ground station"
        );
    }

    #[test]
    fn targets_are_read_from_the_message() {
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        assert_eq!(target_of(&hb), None);
        let text = MavMessage::STATUSTEXT(STATUSTEXT_DATA::default());
        assert_eq!(target_of(&text), None);
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 191,
        });
        assert_eq!(target_of(&list), Some((1, Some(191))));
    }
}
