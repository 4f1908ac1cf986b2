//! Fuzz target: whatever a ground station sends. The input's bytes (see `sailmpc_fuzz`) go
//! through the link's Decoder into a GcsSession (mission, parameter and command services)
//! wired to an Autopilot, as the companion's GCS task does (tests/fuzz_inbound.rs is the
//! bounded property test of the same path). After every frame: no panic, every parameter in
//! range, the stored mission valid. At the end one control step, as the control loop would take
//! it with what the GCS left (mission, mode, parameters): its input, if any, is finite and
//! within the servos' travel.
#![no_main]

use libfuzzer_sys::fuzz_target;

use sailmpc::flight_controller::gcs::GcsSession;
use sailmpc::flight_controller::telemetry::Snapshot;
use sailmpc::guidance::geo::GeoOrigin;
use sailmpc::link::Frame;
use sailmpc::model::{State, TrueWind};
use sailmpc::protocol::mission::Mission;
use sailmpc_fuzz::{autopilot, check_input, for_each_frame, sender, GCS_IDS};

fuzz_target!(|data: &[u8]| {
    let mut gcs = GcsSession::new((1, 1), sailmpc::default_params(), Mission::default());
    let mut ap = autopilot();
    let snap = Snapshot::default();
    let mut now = 0u64;
    for_each_frame(data, GCS_IDS, |frame| {
        now += 10;
        match frame {
            Frame::Message(h, m, _) => {
                gcs.handle(now, sender(&h), &m, &mut ap, &snap);
                gcs.poll(now + 300);
            }
            Frame::Undecoded(r) => {
                gcs.undecodable(sender(&r.header), &r);
            }
        }
        if let Err(e) = gcs.check_consistent() {
            panic!("{e}");
        }
    });
    // One control period 50 m north-east of home (or of a point at sea, with no home yet).
    let home = ap.home().unwrap_or(GeoOrigin::from_degrees(36.0, 120.0));
    let (lat, lon) = (home.lat + 50.0 / 6.371e6, home.lon + 50.0 / 6.371e6);
    let state = State {
        heading: 1.0,
        surge: 2.0,
        ..State::default()
    };
    let wind = TrueWind::from_degrees(5.0, 200.0);
    let d = ap.step(1.0, &state, lat, lon, &wind);
    if let Some(u) = d.input {
        check_input(&ap, u);
    }
    let snap = Snapshot {
        time_ms: 1000,
        state: Some(state),
        lat_lon: Some((lat, lon)),
        wind: Some(wind),
        input: d.input,
        nav: d.nav,
        ..Snapshot::default()
    };
    gcs.telemetry(&snap, &ap, &d.events);
});
