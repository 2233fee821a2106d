//! The Dorsal workbench app as a library; the `dorsal` binary is its command-line front end.
//!
//! - [`runtime`]: the loop of the paper's Figure 1 on named threads (camera, perception,
//!   control, world), and the headless trial runner.
//! - [`plots`], [`results`]: box plots like the paper's Figures 8-10 (SVG, PNG) and the
//!   results files of an analysed trial table.
//! - [`experiment`]: the virtual experiment (protocols, simulated subjects, system facts).
//! - [`gui`]: the eframe window, the shell around the panels and the wgpu 3D viewport.

pub mod experiment;
pub mod gui;
pub mod plots;
pub mod results;
pub mod runtime;
pub mod session;

/// The message of `e` and of its causes, joined by `: `, leaving out a cause whose message the
/// text before it already holds: the file-format, recording and trial-table errors name their
/// OS error in their own message and also report it as their source, which `{:#}` would print
/// twice ("cannot read: No such file or directory (os error 2): No such file ..."). Every error
/// the command line prints and the GUI shows goes through it.
pub fn error_report(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::error_report;

    #[test]
    fn an_error_report_names_each_cause_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let format_error =
            dorsal_drivers::formats::FormatError::Io { file: "a.pcd".into(), action: "cannot read", source: io };
        let report = error_report(&anyhow::Error::new(format_error));
        assert_eq!(report, "a.pcd: cannot read: No such file or directory");
        // A context over a cause it does not repeat keeps both.
        let wrapped = anyhow::Error::msg("bad value 7").context("--params p.json");
        assert_eq!(error_report(&wrapped), "--params p.json: bad value 7");
    }
}
