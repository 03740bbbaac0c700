//! Progress bars on stderr, one way for every long command (runs, training sets, body samples).

use indicatif::{ProgressBar, ProgressState, ProgressStyle};

/// A bar of `total` steps drawn with `template` (indicatif's keys, plus `{rate}`: steps a second, whole),
/// or a hidden one when not `shown` (`--quiet`). indicatif draws nothing when stderr is not a terminal.
pub fn bar(shown: bool, total: u64, template: &str) -> ProgressBar {
    let bar = if shown {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    let style = ProgressStyle::with_template(template)
        .map(|style| {
            style.with_key(
                "rate",
                |state: &ProgressState, w: &mut dyn std::fmt::Write| {
                    let _ = write!(w, "{:.0}", state.per_sec());
                },
            )
        })
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style);
    bar
}
