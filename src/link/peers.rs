//! The table of peers behind one endpoint, without a socket: who is a peer, what each one has
//! sent (its own decoder, so that one peer's partial frame never swallows another's bytes), the
//! MAVLink addresses seen from each (to route replies), when each was last heard (to forget the
//! silent), and who receives a message for a given target.
//!
//! The rules, shared by the three socket edges (the physics' server, the flight controller's
//! ground-station and companion links, the vehicle link):
//! - a sender becomes a peer only through a frame the caller admits (a valid MAVLink frame,
//!   and for the ground stations one the signing policy let through): junk redirects nothing
//!   and leaves no buffer behind; a peer joined by the caller ([`PeerTable::join`]: a TCP
//!   connection, the fixed udpout target) is one from the start and is never forgotten;
//! - beyond [`PeerRules::most`] peers a stranger is not even read (the vehicle link: the first
//!   vehicle heard is the vehicle);
//! - a peer silent for [`PeerRules::expiry`] is forgotten at the next [`PeerTable::expire`]; a
//!   joined one only forgets the addresses it was heard as;
//! - a message for everyone reaches every peer; one with a target reaches the peers that have
//!   been heard as that target, and when none has, what [`Routing::unknown`] says.
//!
//! Time is an argument, so that the rules are tested without waiting.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use super::framing::{Decoder, Frame};

/// A MAVLink (system, component) address; 0 in a target is "any".
pub type Address = (u8, u8);

/// What a table allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerRules {
    /// Silence after which a peer is forgotten (None: never).
    pub expiry: Option<Duration>,
    /// The most peers at once; a stranger beyond them is ignored.
    pub most: usize,
}

impl PeerRules {
    /// Any number of peers, none forgotten.
    pub const OPEN: PeerRules = PeerRules {
        expiry: None,
        most: usize::MAX,
    };
}

/// Which part of a target a peer must have been heard as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Match {
    /// The system alone (a target system 0 is for everyone): every ground station of a
    /// system shares what is addressed to it, as on ArduPilot's links.
    System,
    /// System and component, 0 in either field matching any (a target of (0, 0) is for
    /// everyone).
    Address,
}

/// Who receives a targeted message that no peer has been heard as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unknown {
    /// Every peer.
    Everyone,
    /// The joined peers ([`PeerTable::join`]) only: the fixed udpout target.
    Joined,
    /// No one.
    Nobody,
}

/// How a table routes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Routing {
    /// How a target is matched.
    pub by: Match,
    /// Where a target no one has been heard as goes.
    pub unknown: Unknown,
}

impl Routing {
    /// Whether `target` is for everyone under this matching.
    pub fn is_broadcast(&self, target: Address) -> bool {
        match self.by {
            Match::System => target.0 == 0,
            Match::Address => target == (0, 0),
        }
    }

    fn matches(&self, target: Address, id: Address) -> bool {
        match self.by {
            Match::System => target.0 == id.0,
            Match::Address => {
                (target.0 == 0 || target.0 == id.0) && (target.1 == 0 || target.1 == id.1)
            }
        }
    }
}

struct Peer {
    decoder: Decoder,
    /// Joined by the caller: never forgotten.
    joined: bool,
    /// When it last sent an admitted frame (None: not since it joined, or since it expired).
    last_heard: Option<Instant>,
    /// The MAVLink addresses it has sent as, in the order first seen.
    ids: Vec<Address>,
}

impl Peer {
    fn new(joined: bool) -> Peer {
        Peer {
            decoder: Decoder::new(),
            joined,
            last_heard: None,
            ids: Vec::new(),
        }
    }
}

/// What one read from a sender gave.
#[derive(Default)]
pub struct Received {
    /// The frames the caller admitted, in order.
    pub frames: Vec<Frame>,
    /// Frames with a valid checksum, admitted or not (0: the bytes held no MAVLink, or they
    /// came from a stranger the full table did not read).
    pub valid: usize,
    /// The sender became a peer with these bytes.
    pub joined: bool,
    /// The sender is a peer (after these bytes): false for a stranger that was ignored.
    pub peer: bool,
}

/// The peers behind one endpoint, keyed by `K` (a socket address, a connection number).
pub struct PeerTable<K> {
    rules: PeerRules,
    peers: BTreeMap<K, Peer>,
}

impl<K: Ord + Clone> PeerTable<K> {
    /// An empty table.
    pub fn new(rules: PeerRules) -> Self {
        PeerTable {
            rules,
            peers: BTreeMap::new(),
        }
    }

    /// Makes `key` a peer now, without a frame, never to be forgotten (a TCP connection, the
    /// fixed udpout target). A stranger already heard as `key` stays, now joined.
    pub fn join(&mut self, key: K) {
        self.peers
            .entry(key)
            .or_insert_with(|| Peer::new(true))
            .joined = true;
    }

    /// Forgets `key` (a closed connection); whether it was a peer.
    pub fn leave(&mut self, key: &K) -> bool {
        self.peers.remove(key).is_some()
    }

    /// Takes `bytes` from `from` at `now`: decodes them in the sender's own buffer and keeps
    /// the frames `admit` lets through. A stranger becomes a peer only if one is admitted (and
    /// there is room); otherwise its bytes are dropped with it. An admitted frame makes the
    /// sender heard now, as the address in its header.
    pub fn receive(
        &mut self,
        from: K,
        bytes: &[u8],
        now: Instant,
        mut admit: impl FnMut(&Frame) -> bool,
    ) -> Received {
        let known = self.peers.contains_key(&from);
        if !known && self.peers.len() >= self.rules.most {
            return Received::default();
        }
        let mut peer = self.peers.remove(&from).unwrap_or_else(|| Peer::new(false));
        peer.decoder.push(bytes);
        let mut got = Received::default();
        while let Some(frame) = peer.decoder.next_frame() {
            got.valid += 1;
            if !admit(&frame) {
                continue;
            }
            let header = match &frame {
                Frame::Message(h, _, _) => *h,
                Frame::Undecoded(r) => r.header,
            };
            let id = (
                u8::try_from(header.system_id).unwrap_or(0),
                header.component_id,
            );
            if !peer.ids.contains(&id) {
                peer.ids.push(id);
            }
            got.frames.push(frame);
        }
        if !got.frames.is_empty() {
            peer.last_heard = Some(now);
        }
        got.peer = known || !got.frames.is_empty();
        got.joined = !known && got.peer;
        if got.peer {
            self.peers.insert(from, peer);
        }
        got
    }

    /// Forgets the peers silent for the expiry or longer at `now` (a joined one only forgets
    /// what it was heard as); the keys removed.
    pub fn expire(&mut self, now: Instant) -> Vec<K> {
        let Some(expiry) = self.rules.expiry else {
            return Vec::new();
        };
        let silent = |p: &Peer| {
            p.last_heard
                .is_some_and(|t| now.saturating_duration_since(t) >= expiry)
        };
        let mut gone = Vec::new();
        self.peers.retain(|key, p| {
            if !silent(p) {
                return true;
            }
            if p.joined {
                p.last_heard = None;
                p.ids.clear();
                return true;
            }
            gone.push(key.clone());
            false
        });
        gone
    }

    /// Whether a peer has been heard as `id`.
    pub fn has_heard(&self, id: Address) -> bool {
        self.peers.values().any(|p| p.ids.contains(&id))
    }

    /// Peers that have been heard since they joined or last expired.
    pub fn heard(&self) -> usize {
        self.peers
            .values()
            .filter(|p| p.last_heard.is_some())
            .count()
    }

    /// Every peer, heard or joined.
    pub fn len(&self) -> usize {
        self.peers.len()
    }

    /// Whether there is no peer.
    pub fn is_empty(&self) -> bool {
        self.peers.is_empty()
    }

    /// The peers, in key order.
    pub fn keys(&self) -> impl Iterator<Item = &K> {
        self.peers.keys()
    }

    /// Who receives a message for `target`, in key order.
    pub fn route(&self, target: Address, routing: Routing) -> Vec<K> {
        let all = || self.peers.keys().cloned().collect();
        if routing.is_broadcast(target) {
            return all();
        }
        let heard: Vec<K> = self
            .peers
            .iter()
            .filter(|(_, p)| p.ids.iter().any(|&id| routing.matches(target, id)))
            .map(|(k, _)| k.clone())
            .collect();
        if !heard.is_empty() {
            return heard;
        }
        match routing.unknown {
            Unknown::Everyone => all(),
            Unknown::Joined => self
                .peers
                .iter()
                .filter(|(_, p)| p.joined)
                .map(|(k, _)| k.clone())
                .collect(),
            Unknown::Nobody => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::Framer;
    use mavlink::dialects::ardupilotmega::{MavMessage, HEARTBEAT_DATA};

    const EVERYONE: Routing = Routing {
        by: Match::Address,
        unknown: Unknown::Everyone,
    };
    const GCS: Routing = Routing {
        by: Match::System,
        unknown: Unknown::Joined,
    };

    fn heartbeat_from(id: Address) -> Vec<u8> {
        Framer::new(id.0, id.1).frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
    }

    fn any(_: &Frame) -> bool {
        true
    }

    #[test]
    fn a_sender_becomes_a_peer_only_through_an_admitted_frame() {
        let t0 = Instant::now();
        let mut table = PeerTable::new(PeerRules::OPEN);
        let junk = table.receive(1, b"not mavlink at all", t0, any);
        assert!(!junk.peer && !junk.joined && junk.valid == 0);
        assert!(table.is_empty(), "junk leaves nothing behind");
        let refused = table.receive(2, &heartbeat_from((255, 190)), t0, |_| false);
        assert_eq!((refused.valid, refused.frames.len()), (1, 0));
        assert!(
            !refused.peer && table.is_empty(),
            "a refused frame makes no peer"
        );
        assert!(!table.has_heard((255, 190)));
        let ok = table.receive(2, &heartbeat_from((255, 190)), t0, any);
        assert!(ok.peer && ok.joined);
        assert_eq!(ok.frames.len(), 1);
        assert!(table.has_heard((255, 190)));
        let again = table.receive(2, b"junk from a peer", t0, any);
        assert!(again.peer && !again.joined, "a peer's junk keeps it a peer");
        assert_eq!(table.keys().collect::<Vec<_>>(), vec![&2]);
    }

    #[test]
    fn each_peer_has_its_own_buffer() {
        let t0 = Instant::now();
        let mut table = PeerTable::new(PeerRules::OPEN);
        let a = heartbeat_from((1, 1));
        let b = heartbeat_from((2, 1));
        table.join("a");
        table.join("b");
        // Half a frame from each, interleaved: each completes in its own buffer.
        let (a1, a2) = a.split_at(5);
        let (b1, b2) = b.split_at(7);
        assert!(table.receive("a", a1, t0, any).frames.is_empty());
        assert!(table.receive("b", b1, t0, any).frames.is_empty());
        assert_eq!(table.receive("a", a2, t0, any).frames.len(), 1);
        assert_eq!(table.receive("b", b2, t0, any).frames.len(), 1);
        assert!(table.has_heard((1, 1)) && table.has_heard((2, 1)));
    }

    #[test]
    fn a_full_table_ignores_strangers_without_reading_them() {
        let t0 = Instant::now();
        let mut table = PeerTable::new(PeerRules {
            expiry: None,
            most: 1,
        });
        assert!(table.receive(1, &heartbeat_from((1, 1)), t0, any).joined);
        let stranger = table.receive(2, &heartbeat_from((9, 1)), t0, any);
        assert!(!stranger.peer && stranger.valid == 0 && stranger.frames.is_empty());
        assert!(!table.has_heard((9, 1)));
        let mut joined = PeerTable::new(PeerRules {
            expiry: None,
            most: 1,
        });
        joined.join(7);
        assert!(!joined.receive(1, &heartbeat_from((1, 1)), t0, any).peer);
        assert!(joined.receive(7, &heartbeat_from((1, 1)), t0, any).peer);
    }

    #[test]
    fn the_silent_expire_and_a_joined_peer_only_forgets_its_addresses() {
        let t0 = Instant::now();
        let expiry = Duration::from_secs(30);
        let mut table = PeerTable::new(PeerRules {
            expiry: Some(expiry),
            most: usize::MAX,
        });
        table.join(0);
        assert_eq!((table.len(), table.heard()), (1, 0), "joined, not heard");
        table.receive(0, &heartbeat_from((255, 190)), t0, any);
        table.receive(1, &heartbeat_from((255, 191)), t0, any);
        let later = t0 + Duration::from_secs(20);
        table.receive(2, &heartbeat_from((254, 1)), later, any);
        // A datagram with nothing admitted does not count as hearing from it.
        table.receive(1, b"junk", later, any);
        assert_eq!(table.heard(), 3);
        assert!(table
            .expire(t0 + expiry - Duration::from_millis(1))
            .is_empty());
        assert_eq!(table.expire(t0 + expiry), vec![1]);
        assert_eq!(table.keys().collect::<Vec<_>>(), vec![&0, &2]);
        assert!(
            !table.has_heard((255, 190)),
            "the joined peer forgot its address"
        );
        assert!(!table.has_heard((255, 191)));
        assert!(table.has_heard((254, 1)));
        assert_eq!((table.len(), table.heard()), (2, 1));
        let mut never = PeerTable::new(PeerRules::OPEN);
        never.receive(1, &heartbeat_from((1, 1)), t0, any);
        assert!(never.expire(t0 + Duration::from_secs(3600)).is_empty());
    }

    #[test]
    fn replies_go_to_the_peers_heard_as_the_target() {
        let t0 = Instant::now();
        let mut table = PeerTable::new(PeerRules::OPEN);
        table.join(0); // a connection that has not spoken
        table.receive(1, &heartbeat_from((255, 190)), t0, any);
        table.receive(2, &heartbeat_from((255, 230)), t0, any);
        table.receive(3, &heartbeat_from((1, 191)), t0, any);
        assert_eq!(table.route((0, 0), EVERYONE), vec![0, 1, 2, 3]);
        assert_eq!(table.route((255, 190), EVERYONE), vec![1]);
        assert_eq!(table.route((255, 0), EVERYONE), vec![1, 2]);
        assert_eq!(table.route((0, 191), EVERYONE), vec![3]);
        assert_eq!(
            table.route((7, 1), EVERYONE),
            vec![0, 1, 2, 3],
            "unknown: all"
        );
        // By system: both ground stations of system 255 hear what is for either.
        assert_eq!(table.route((255, 190), GCS), vec![1, 2]);
        assert_eq!(table.route((0, 1), GCS), vec![0, 1, 2, 3], "system 0: all");
        assert_eq!(
            table.route((7, 1), GCS),
            vec![0],
            "unknown: the joined peer"
        );
        let nobody = Routing {
            by: Match::System,
            unknown: Unknown::Nobody,
        };
        assert!(table.route((7, 1), nobody).is_empty());
        assert_eq!(table.route((1, 1), nobody), vec![3]);
    }

    #[test]
    fn a_joined_peer_that_speaks_is_routed_to_as_any_other() {
        let t0 = Instant::now();
        let mut table = PeerTable::new(PeerRules::OPEN);
        table.join(0);
        table.receive(1, &heartbeat_from((255, 190)), t0, any);
        assert_eq!(table.route((255, 1), GCS), vec![1], "not the joined peer");
        let r = table.receive(0, &heartbeat_from((255, 230)), t0, any);
        assert!(r.peer && !r.joined, "joined already");
        assert_eq!(table.route((255, 1), GCS), vec![0, 1]);
        assert!(table.leave(&0) && !table.leave(&0));
        assert_eq!(table.route((9, 9), GCS), Vec::<i32>::new());
    }
}
