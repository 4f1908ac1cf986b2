//! The `--controllers` option shared by `experiment` and `sweep`: a comma-separated list of
//! controller slugs, each checked by name.

use anyhow::Context;

use sailmpc::control::ControllerKind;

/// The default `--controllers` value: every controller, in report order.
pub const ALL: &str = "collaborative,separated,offset-free,ardupilot";

/// The controllers named in `slugs`; an unknown name is an error that lists the known ones.
pub fn parse(slugs: &[String]) -> anyhow::Result<Vec<ControllerKind>> {
    slugs
        .iter()
        .map(|s| {
            ControllerKind::from_slug(s.trim()).with_context(|| {
                let known: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.slug()).collect();
                format!(
                    "--controllers: unknown controller `{s}` (known: {})",
                    known.join(", ")
                )
            })
        })
        .collect()
}
