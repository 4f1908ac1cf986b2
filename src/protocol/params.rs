//! Parameter protocol, vehicle side, over tables of definitions that live beside their users.
//!
//! Each module declares its parameters ArduPilot style (`pub const PARAMS: &[ParamDef]`);
//! [`ParamStore`] joins the tables and enforces ranges, [`ParamServer`] serves the store over
//! <https://mavlink.io/en/services/parameter.html>. Choices where the spec leaves room:
//!
//! - Values are C-cast on the wire (the vehicle advertises PARAM_ENCODE_C_CAST): a
//!   [`ParamKind::Real32`] goes out as MAV_PARAM_TYPE_REAL32, a [`ParamKind::Int`] as
//!   MAV_PARAM_TYPE_INT32 whose float field holds the integer's value, as ArduPilot does, so a
//!   GCS offers an integer editor. Int ranges stay within ±2^24, where f32 is exact.
//! - PARAM_REQUEST_LIST is answered paced, a burst per interval drained by `poll`, because the
//!   spec asks for pauses so a list does not crowd telemetry off a radio link. A new request
//!   restarts the list (every PARAM_VALUE is broadcast, so all GCSs share one pass).
//! - An unknown name or index gets no PARAM_VALUE (there is none to give). An unknown or
//!   refused PARAM_SET also gets a STATUSTEXT warning saying why; an unknown
//!   PARAM_REQUEST_READ stays silent, as in ArduPilot, since QGC probes for ArduPilot
//!   parameters and would pop up a warning for each.
//! - A refused PARAM_SET is answered with the unchanged value, as the spec requires.

use super::{addressed_to, status_text, Address, Outgoing};
pub use crate::params::{ParamDef, ParamError, ParamKind, ParamStore, NAME_MAX};
use mavlink::dialects::ardupilotmega::{MavMessage, MavParamType, MavSeverity, PARAM_VALUE_DATA};
use mavlink::types::CharArray;

/// The wire type of a parameter kind (values are C-cast into PARAM_VALUE's float).
fn wire_type(kind: ParamKind) -> MavParamType {
    match kind {
        ParamKind::Real32 => MavParamType::MAV_PARAM_TYPE_REAL32,
        ParamKind::Int => MavParamType::MAV_PARAM_TYPE_INT32,
    }
}

/// How fast a PARAM_REQUEST_LIST answer goes out: `burst` values every `interval_ms`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pacing {
    /// Values per burst (at least 1).
    pub burst: usize,
    /// Time between bursts.
    pub interval_ms: u64,
}

impl Default for Pacing {
    /// 100 values a second, about 3.7 kB/s: under half of a 57600 baud radio.
    fn default() -> Self {
        Pacing {
            burst: 5,
            interval_ms: 50,
        }
    }
}

/// The vehicle's side of the parameter protocol over a [`ParamStore`].
#[derive(Debug)]
pub struct ParamServer {
    own: Address,
    store: ParamStore,
    pacing: Pacing,
    /// Index the list goes on from, while one is being sent.
    list_next: Option<usize>,
    next_burst_ms: u64,
    changed: bool,
}

impl ParamServer {
    /// Serves `store` as the component `own`.
    pub fn new(own: Address, store: ParamStore) -> Self {
        ParamServer {
            own,
            store,
            pacing: Pacing::default(),
            list_next: None,
            next_burst_ms: 0,
            changed: false,
        }
    }

    /// The same server sending lists at another pace.
    pub fn with_pacing(mut self, pacing: Pacing) -> Self {
        self.pacing = pacing;
        self
    }

    /// The parameters.
    pub fn store(&self) -> &ParamStore {
        &self.store
    }

    /// Whether a GCS changed a value since the last call, so the caller persists the store.
    pub fn take_changed(&mut self) -> bool {
        std::mem::take(&mut self.changed)
    }

    /// Whether a list is still being sent.
    pub fn is_listing(&self) -> bool {
        self.list_next.is_some()
    }

    /// The PARAM_VALUE (broadcast) for the parameter at `index`.
    pub fn value_message(&self, index: usize) -> Option<Outgoing> {
        let (def, value) = self.store.by_index(index)?;
        // `new` keeps the count within i16, so both casts are exact.
        Some(Outgoing::broadcast(MavMessage::PARAM_VALUE(
            PARAM_VALUE_DATA {
                param_value: value,
                param_count: self.store.len() as u16,
                param_index: index as u16,
                param_id: param_id(def.name),
                param_type: wire_type(def.kind),
            },
        )))
    }

    /// Answers one message; `from` is unused because every answer is broadcast.
    pub fn handle(&mut self, now_ms: u64, _from: Address, msg: &MavMessage) -> Vec<Outgoing> {
        let own = self.own;
        let for_us = |system, component| addressed_to(own, system, component);
        match msg {
            MavMessage::PARAM_REQUEST_LIST(m) if for_us(m.target_system, m.target_component) => {
                self.list_next = Some(0);
                self.next_burst_ms = now_ms;
                self.poll(now_ms)
            }
            MavMessage::PARAM_REQUEST_READ(m) if for_us(m.target_system, m.target_component) => {
                let index = if m.param_index == -1 {
                    param_name(&m.param_id).and_then(|name| self.store.index_of(name))
                } else {
                    usize::try_from(m.param_index).ok()
                };
                index
                    .and_then(|i| self.value_message(i))
                    .into_iter()
                    .collect()
            }
            MavMessage::PARAM_SET(m) if for_us(m.target_system, m.target_component) => {
                self.on_set(&m.param_id, m.param_value)
            }
            _ => Vec::new(),
        }
    }

    /// Sends the next burst of a list when it is due.
    pub fn poll(&mut self, now_ms: u64) -> Vec<Outgoing> {
        let Some(start) = self.list_next else {
            return Vec::new();
        };
        if now_ms < self.next_burst_ms {
            return Vec::new();
        }
        let end = (start + self.pacing.burst.max(1)).min(self.store.len());
        let out = (start..end).filter_map(|i| self.value_message(i)).collect();
        self.list_next = (end < self.store.len()).then_some(end);
        self.next_burst_ms = now_ms + self.pacing.interval_ms;
        out
    }

    fn on_set(&mut self, id: &CharArray<NAME_MAX>, value: f32) -> Vec<Outgoing> {
        let warn = |text: &str| status_text(MavSeverity::MAV_SEVERITY_WARNING, text);
        let Some(name) = param_name(id) else {
            return vec![warn("PARAM_SET with an unreadable name")];
        };
        let Some(index) = self.store.index_of(name) else {
            return vec![warn(&format!("unknown parameter {name}"))];
        };
        let refusal = match self.store.set(name, value) {
            Ok(old) => {
                self.changed |= old != value;
                None
            }
            Err(err) => Some(warn(&err.to_string())),
        };
        // Answered with the value now held: the new one, or the old one when refused.
        self.value_message(index)
            .into_iter()
            .chain(refusal)
            .collect()
    }
}

/// `name` as a `param_id`: NUL-padded when shorter than 16, no NUL at exactly 16.
pub fn param_id(name: &str) -> CharArray<NAME_MAX> {
    let mut bytes = [0u8; NAME_MAX];
    let len = name.len().min(NAME_MAX);
    bytes[..len].copy_from_slice(&name.as_bytes()[..len]);
    CharArray::new(bytes)
}

/// The name in a `param_id`: up to the first NUL, or all 16 bytes; `None` if not UTF-8.
pub fn param_name(id: &CharArray<NAME_MAX>) -> Option<&str> {
    let bytes: &[u8; NAME_MAX] = id;
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(NAME_MAX);
    std::str::from_utf8(&bytes[..end]).ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA,
    };

    const OWN: Address = (1, 1);
    const GCS: Address = (255, 190);

    const fn real(name: &'static str, default: f32, min: f32, max: f32) -> ParamDef {
        ParamDef::real(name, default, min, max, "", "test parameter")
    }

    const GUIDANCE: &[ParamDef] = &[
        real("WP_RADIUS", 5.0, 1.0, 100.0),
        real("LOS_LOOKAHEAD", 20.0, 1.0, 500.0),
        // Exactly 16 characters: no NUL in its param_id.
        real("SAIL_XTRACK_MAXX", 30.0, 0.0, 1000.0),
    ];
    const CONTROL: &[ParamDef] = &[
        ParamDef {
            kind: ParamKind::Int,
            ..real("MPC_N", 10.0, 1.0, 50.0)
        },
        real("MPC_QY_YAW", 1.0, 0.0, 1e6),
        ParamDef {
            kind: ParamKind::Int,
            ..real("CTRL_TYPE", 0.0, 0.0, 2.0)
        },
        real("RUD_MAX", 35.0, 0.0, 60.0),
    ];

    fn server() -> ParamServer {
        let store = ParamStore::new(&[GUIDANCE, CONTROL]).expect("valid tables");
        ParamServer::new(OWN, store)
    }

    fn values(out: &[Outgoing]) -> Vec<PARAM_VALUE_DATA> {
        out.iter()
            .filter_map(|o| match &o.msg {
                MavMessage::PARAM_VALUE(m) => Some(m.clone()),
                _ => None,
            })
            .collect()
    }

    fn read_by_name(name: &str) -> MavMessage {
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: OWN.0,
            target_component: OWN.1,
            param_id: param_id(name),
        })
    }

    fn read_by_index(index: i16) -> MavMessage {
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: OWN.0,
            target_component: OWN.1,
            param_id: param_id(""),
        })
    }

    fn set(name: &str, value: f32) -> MavMessage {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: OWN.0,
            target_component: OWN.1,
            param_id: param_id(name),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }

    #[test]
    fn list_is_paced_and_has_consistent_index_and_count() {
        let mut server = server().with_pacing(Pacing {
            burst: 3,
            interval_ms: 50,
        });
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: OWN.0,
            target_component: 0,
        });
        let mut all = values(&server.handle(0, GCS, &list));
        assert_eq!(all.len(), 3);
        assert!(server.poll(49).is_empty());
        all.extend(values(&server.poll(50)));
        all.extend(values(&server.poll(100)));
        assert!(!server.is_listing());
        assert!(server.poll(150).is_empty());

        let store = server.store();
        assert_eq!(all.len(), store.len());
        for (index, value) in all.iter().enumerate() {
            assert_eq!(usize::from(value.param_index), index);
            assert_eq!(usize::from(value.param_count), store.len());
            let name = param_name(&value.param_id).expect("utf-8");
            assert_eq!(store.index_of(name), Some(index));
            assert_eq!(store.get(name), Some(value.param_value));
        }
        let types: Vec<_> = all.iter().map(|v| v.param_type).collect();
        assert_eq!(types[3], MavParamType::MAV_PARAM_TYPE_INT32);
        assert_eq!(types[4], MavParamType::MAV_PARAM_TYPE_REAL32);
    }

    #[test]
    fn read_by_name_and_by_index_and_unknown_stays_silent() {
        let mut server = server();
        let by_name = server.handle(0, GCS, &read_by_name("RUD_MAX"));
        let by_index = server.handle(0, GCS, &read_by_index(6));
        assert_eq!(by_name, by_index);
        assert_eq!(by_name[0].target, crate::protocol::BROADCAST);
        assert_eq!(values(&by_name)[0].param_value, 35.0);
        assert!(server.handle(0, GCS, &read_by_name("NO_SUCH")).is_empty());
        assert!(server.handle(0, GCS, &read_by_index(7)).is_empty());
        assert!(server.handle(0, GCS, &read_by_index(-2)).is_empty());
    }

    #[test]
    fn set_is_echoed_and_reported_changed() {
        let mut server = server();
        let out = server.handle(0, GCS, &set("WP_RADIUS", 8.5));
        assert_eq!(out.len(), 1);
        let value = &values(&out)[0];
        assert_eq!(value.param_value, 8.5);
        assert_eq!(param_name(&value.param_id), Some("WP_RADIUS"));
        assert_eq!(server.store().get("WP_RADIUS"), Some(8.5));
        assert!(server.take_changed());
        assert!(!server.take_changed());
        // Setting the value it already has is no change to persist.
        server.handle(0, GCS, &set("WP_RADIUS", 8.5));
        assert!(!server.take_changed());
    }

    #[test]
    fn refused_set_echoes_the_old_value_with_a_warning() {
        let mut server = server();
        for bad in [
            set("WP_RADIUS", 500.0),
            set("WP_RADIUS", f32::NAN),
            set("WP_RADIUS", f32::INFINITY),
            set("MPC_N", 10.5),
        ] {
            let out = server.handle(0, GCS, &bad);
            let echoed = &values(&out)[0];
            let name = param_name(&echoed.param_id).expect("utf-8");
            assert_eq!(Some(echoed.param_value), server.store().get(name));
            assert!(matches!(out[1].msg, MavMessage::STATUSTEXT(_)));
        }
        assert_eq!(server.store().get("WP_RADIUS"), Some(5.0));
        assert_eq!(server.store().get("MPC_N"), Some(10.0));
        assert!(!server.take_changed());
        let out = server.handle(0, GCS, &set("NO_SUCH", 1.0));
        assert!(values(&out).is_empty());
        assert!(matches!(
            out[..],
            [Outgoing {
                msg: MavMessage::STATUSTEXT(_),
                ..
            }]
        ));
    }

    #[test]
    fn errors_name_parameter_value_and_range() {
        let mut store = ParamStore::new(&[GUIDANCE]).expect("valid");
        let err = store.set("WP_RADIUS", 500.0).expect_err("out of range");
        assert_eq!(err.to_string(), "WP_RADIUS: 500 outside [1, 100]");
        assert_eq!(store.set("WP_RADIUS", 2.0), Ok(5.0));
        assert!(matches!(
            store.set("X", 1.0),
            Err(ParamError::Unknown { .. })
        ));
    }

    #[test]
    fn sixteen_char_names_round_trip_without_nul() {
        let id = param_id("SAIL_XTRACK_MAXX");
        assert!(id.iter().all(|&b| b != 0));
        assert_eq!(param_name(&id), Some("SAIL_XTRACK_MAXX"));
        let short = param_id("MPC_N");
        assert_eq!(&short[..6], b"MPC_N\0");
        assert_eq!(param_name(&short), Some("MPC_N"));

        let mut server = server();
        let out = server.handle(0, GCS, &set("SAIL_XTRACK_MAXX", 42.0));
        assert_eq!(values(&out)[0].param_id, id);
        assert_eq!(server.store().get("SAIL_XTRACK_MAXX"), Some(42.0));
    }

    #[test]
    fn bad_definitions_are_rejected() {
        static DUP: &[ParamDef] = &[real("WP_RADIUS", 1.0, 0.0, 2.0)];
        static LONG: &[ParamDef] = &[real("SEVENTEEN_CHARS_X", 1.0, 0.0, 2.0)];
        static LOWER: &[ParamDef] = &[real("wp_radius", 1.0, 0.0, 2.0)];
        static DEFAULT: &[ParamDef] = &[real("A", 3.0, 0.0, 2.0)];
        static RANGE: &[ParamDef] = &[real("A", 1.0, 2.0, 0.0)];
        static INT_RANGE: &[ParamDef] = &[ParamDef {
            kind: ParamKind::Int,
            ..real("A", 1.0, 0.5, 2.0)
        }];
        let err = |tables: &[&'static [ParamDef]]| ParamStore::new(tables).expect_err("bad");
        assert!(
            matches!(err(&[GUIDANCE, DUP]), ParamError::Duplicate { name } if name == "WP_RADIUS")
        );
        assert!(matches!(err(&[LONG]), ParamError::BadName { .. }));
        assert!(matches!(err(&[LOWER]), ParamError::BadName { .. }));
        assert!(matches!(err(&[DEFAULT]), ParamError::BadDefault { .. }));
        assert!(matches!(err(&[RANGE]), ParamError::BadRange { .. }));
        assert!(matches!(err(&[INT_RANGE]), ParamError::BadRange { .. }));
    }

    #[test]
    fn requests_for_other_components_are_ignored() {
        let mut server = server();
        let msg = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: OWN.0,
            target_component: 191,
        });
        assert!(server.handle(0, GCS, &msg).is_empty());
        assert!(!server.is_listing());
    }
}
