use sailmpc::control::ControllerKind;
use sailmpc::experiment::run;
use sailmpc::guidance::GuidanceConfig;
use sailmpc::scenario::Scenario;
fn main() {
    let sw = Scenario::from_file("sitl/sidewind.toml".as_ref()).unwrap();
    let fp = Scenario::from_file("sitl/four_point.toml".as_ref()).unwrap();
    for k in ControllerKind::ALL {
        let t0 = std::time::Instant::now();
        let r = run(&sw, k, GuidanceConfig::default(), &mut |_| {});
        let el = t0.elapsed();
        print!("{:14} sidewind {:?} fb {}: ", k.slug(), el, r.fallbacks);
        for (a, b) in [(30.0, 50.0), (80.0, 100.0), (130.0, 150.0)] {
            let w: Vec<_> = r.series.window(a, b).collect();
            let roll = w
                .iter()
                .map(|s| s.state.heel.abs().to_degrees())
                .sum::<f64>()
                / w.len() as f64;
            let yaw = w
                .iter()
                .map(|s| sailmpc::model::wrap_pi(s.state.heading - 90f64.to_radians()).to_degrees())
                .sum::<f64>()
                / w.len() as f64;
            let sail = w.iter().map(|s| s.input.sail.to_degrees()).sum::<f64>() / w.len() as f64;
            let rud = w.iter().map(|s| s.input.rudder.to_degrees()).sum::<f64>() / w.len() as f64;
            let u = w.iter().map(|s| s.state.surge).sum::<f64>() / w.len() as f64;
            print!(" | roll {roll:.2} yaw {yaw:.2} sail {sail:.1} rud {rud:.2} u {u:.2}");
        }
        println!();
        let t0 = std::time::Instant::now();
        let r = run(&fp, k, GuidanceConfig::default(), &mut |_| {});
        let roll_mean = r
            .series
            .samples
            .iter()
            .map(|s| s.state.heel.abs().to_degrees())
            .sum::<f64>()
            / r.series.samples.len() as f64;
        let roll_max = r
            .series
            .samples
            .iter()
            .map(|s| s.state.heel.abs().to_degrees())
            .fold(0.0, f64::max);
        let xt: f64 = r
            .series
            .samples
            .iter()
            .filter_map(|s| s.notes.cross_track)
            .map(f64::abs)
            .fold(0.0, f64::max);
        println!("   four-point {:?} arr {:?} roll mean {roll_mean:.2} max {roll_max:.2} max xt {xt:.1} fb {}", t0.elapsed(), r.arrivals.iter().map(|a| a.t).collect::<Vec<_>>(), r.fallbacks);
    }
}
