//! Generates the hidden test boats of `tests/data/boats/` once, from a fixed seed: each differs
//! from Fujin by 20-40 % (either way) in five to seven of the nine coefficients `identify`
//! fits, chosen at random. Run `cargo run --release --example make_hidden_boats`; the files are
//! committed, and `truth.toml` beside them holds the scales the tests compare against. Nothing
//! reads this program at test time: the boats are data, hidden from the controller and from
//! the fit, which start from Fujin.

use std::fmt::Write as _;
use std::path::Path;

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sailmpc::identify::{BaseBoat, Coefficient, Scales};

/// The seed the committed files were made with.
const SEED: u64 = 15;
/// How many boats.
const BOATS: usize = 3;

fn main() -> anyhow::Result<()> {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let base = BaseBoat::fujin();
    let dir = Path::new("tests/data/boats");
    std::fs::create_dir_all(dir)?;
    let mut truth = String::from(
        "# The scale factors of the hidden boats, as made by examples/make_hidden_boats.rs\n\
         # (seed 15). 1 = Fujin. The tests compare what `identify` recovers with these.\n",
    );
    for k in 1..=BOATS {
        let count = rng.gen_range(5..=7);
        let mut chosen = Coefficient::ALL.to_vec();
        chosen.shuffle(&mut rng);
        chosen.truncate(count);
        chosen.sort();
        let mut scales = Scales::default();
        for c in &chosen {
            let size = rng.gen_range(0.20..=0.40);
            let up: bool = rng.gen();
            let s: f64 = if up { 1.0 + size } else { 1.0 - size };
            scales.set(*c, (s * 1000.0).round() / 1000.0);
        }
        let name = format!("hidden_{k}");
        let mut head = format!(
            "# Hidden test boat {k} (examples/make_hidden_boats.rs, seed {SEED}): Fujin with these\n\
             # scale factors (see README \"System identification\" for the fields each multiplies):\n"
        );
        let _ = writeln!(truth, "\n[{name}]");
        for c in Coefficient::ALL {
            let _ = writeln!(head, "#   {:16} {:.3}", c.slug(), scales.get(c));
            let _ = writeln!(truth, "{} = {:.3}", c.slug(), scales.get(c));
        }
        head.push('\n');
        let text = base.scaled_toml(&scales, &name)?;
        std::fs::write(dir.join(format!("{name}.toml")), head + &text)?;
    }
    std::fs::write(dir.join("truth.toml"), truth)?;
    println!(
        "wrote {BOATS} hidden boats and truth.toml to {}",
        dir.display()
    );
    Ok(())
}
