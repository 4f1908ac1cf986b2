//! The layers, checked: the core crate depends on neither tokio nor mavlink, and inside the
//! `sailmpc` crate every module imports only modules below it (docs/architecture.md has the
//! picture). The compiler keeps the first; this test keeps the second, which one crate alone
//! cannot: a module that reaches up fails here with the file and the line.

use std::path::{Path, PathBuf};

/// The `sailmpc` crate's modules, bottom to top, by level. A module may use the modules of
/// the levels below its own (and the core crate's, re-exported at the crate root), never its
/// siblings' or those above: the emulator's physics face (`sitl`), the flight controller and
/// the companion share what they need through `vehicle_link`, `autopilot` and `protocol`,
/// not each other.
const LEVELS: &[&[&str]] = &[
    &["plot"],
    &["link"],
    &["protocol"],
    &["autopilot", "vehicle_link"],
    &["physics", "flight_controller", "companion"],
    &["firmware"],
    &["experiment"],
    &["identify"],
    &["sweep"],
];

/// Modules of the core crate, re-exported by `sailmpc` under the same names: below all.
const CORE: &[&str] = &["model", "params", "control", "guidance", "scenario"];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The production code of a source file: comments dropped, and everything from the first
/// `#[cfg(test)]` on (the tests sit at the end of each file here, or in a `tests.rs`).
fn production_lines(path: &Path) -> Vec<(usize, String)> {
    if path.file_name().is_some_and(|n| n == "tests.rs") {
        return Vec::new();
    }
    let text = std::fs::read_to_string(path).expect("readable source");
    text.lines()
        .enumerate()
        .take_while(|(_, l)| l.trim() != "#[cfg(test)]")
        .filter(|(_, l)| !l.trim_start().starts_with("//"))
        .map(|(i, l)| (i + 1, l.to_string()))
        .collect()
}

/// The crate modules a line names as `crate::module` (or `use crate::{a, b}` on one line).
fn named_modules(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            out.extend(
                group[..end]
                    .split(',')
                    .map(|s| s.trim().split("::").next().unwrap_or("").to_string()),
            );
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            out.push(name);
        }
    }
    out
}

fn level(module: &str) -> Option<usize> {
    LEVELS.iter().position(|l| l.contains(&module))
}

/// The source files of `module`: its folder, or its single file.
fn module_files(module: &str) -> Vec<PathBuf> {
    let mut files = Vec::new();
    rust_files(&Path::new("src").join(module), &mut files);
    let single = Path::new("src").join(format!("{module}.rs"));
    if single.exists() {
        files.push(single);
    }
    files
}

#[test]
fn the_core_crate_depends_on_neither_tokio_nor_mavlink() {
    let text = std::fs::read_to_string("crates/sailmpc-core/Cargo.toml").expect("core manifest");
    let manifest: toml::Table = toml::from_str(&text).expect("valid TOML");
    for section in ["dependencies", "dev-dependencies", "build-dependencies"] {
        if let Some(deps) = manifest.get(section).and_then(|d| d.as_table()) {
            for banned in ["tokio", "mavlink"] {
                assert!(
                    !deps.contains_key(banned),
                    "crates/sailmpc-core [{section}] has {banned}: the core is free of I/O"
                );
            }
        }
    }
}

#[test]
fn every_module_imports_only_the_levels_below_it() {
    let mut wrong = Vec::new();
    for (lv, modules) in LEVELS.iter().enumerate() {
        for module in modules.iter() {
            let files = module_files(module);
            assert!(!files.is_empty(), "no source for module {module}");
            for f in &files {
                for (n, line) in production_lines(f) {
                    for used in named_modules(&line) {
                        let ok = used == *module
                            || CORE.contains(&used.as_str())
                            || level(&used).is_some_and(|u| u < lv);
                        if !ok {
                            wrong.push(format!("{}:{n}: {module} uses {used}", f.display()));
                        }
                    }
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "imports reaching up or sideways:\n{}",
        wrong.join("\n")
    );
}

/// Items of the crate root that are not modules (the parameter registry functions).
fn is_root_item(name: &str) -> bool {
    ROOT_ITEMS.contains(&name)
}

/// The crate root's own items: the parameter registry, which lists every layer's tables. No
/// layer calls it (`the_parameter_registry_is_reached_only_from_the_command_line`): each takes
/// the parameters it is given, so the root depends on the layers and never the other way.
const ROOT_ITEMS: &[&str] = &["param_tables", "default_params", "flight_controller_params"];

#[test]
fn the_module_list_covers_every_module_of_the_crate() {
    let lib = std::fs::read_to_string("src/lib.rs").expect("lib.rs");
    for line in lib.lines() {
        if let Some(m) = line.strip_prefix("pub mod ") {
            let m = m.trim_end_matches(';');
            assert!(
                level(m).is_some(),
                "src/lib.rs declares {m}, which LEVELS does not place"
            );
        }
    }
}

#[test]
fn the_parameter_registry_is_reached_only_from_the_command_line() {
    // The registry (crate root) lists every layer's tables, so a layer that called it would
    // depend on the layers above it (and on itself) through the back door: a cycle. Only the
    // command line (src/cli, src/main.rs, outside the library) builds the store and passes it
    // in; tests may call it.
    let mut wrong = Vec::new();
    for module in LEVELS.iter().flat_map(|l| l.iter()) {
        for f in &module_files(module) {
            for (n, line) in production_lines(f) {
                if named_modules(&line).iter().any(|u| is_root_item(u)) {
                    wrong.push(format!("{}:{n}", f.display()));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "pass the parameters in rather than calling the registry:\n{}",
        wrong.join("\n")
    );
}
