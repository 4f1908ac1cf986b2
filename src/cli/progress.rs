//! A progress bar on standard error for long runs (hidden when stderr is not a terminal).

use indicatif::{ProgressBar, ProgressStyle};

/// A bar counting to 1000 (per mille of the work), labelled `label`.
pub fn bar(label: &str) -> ProgressBar {
    let bar = ProgressBar::new(1000);
    let style =
        ProgressStyle::with_template("{msg:>12} [{bar:40}] {percent:>3}% {elapsed_precise}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
    bar.set_style(style);
    bar.set_message(label.to_string());
    bar
}

/// A callback that moves `bar` to `fraction` of the way.
pub fn updater(bar: &ProgressBar) -> impl FnMut(f64) + '_ {
    move |fraction| bar.set_position((fraction.clamp(0.0, 1.0) * 1000.0) as u64)
}
