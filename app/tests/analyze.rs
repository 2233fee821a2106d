//! `dorsal analyze`: files, the JSON contract on stdout, and errors naming file, line and column.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../core/tests/fixtures/stats").join(name)
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dorsal-analyze-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn analyze_writes_results_and_prints_the_contract() {
    let out = out_dir("ok");
    let run = Command::new(env!("CARGO_BIN_EXE_dorsal"))
        .args(["analyze", fixture("analysis_trials.csv").to_str().unwrap(), "--out", out.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let got: Value = serde_json::from_slice(&run.stdout).unwrap();
    let expected: Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("analysis_expected.json")).unwrap()).unwrap();
    // The contract's numbers are SciPy's (the full comparison is drivers/tests/trials_csv.rs).
    for (path, g, w) in [
        ("block 1 median", &got["phases"][0]["blocks"][0]["median_s"], &expected["expected"]["phases"][0]["blocks"][0]["median_s"]),
        ("friedman p", &got["phases"][0]["friedman_blocks"]["p"], &expected["expected"]["phases"][0]["friedman_blocks"]["p"]),
        ("phase comparison p", &got["phase_comparison"][0]["p"], &expected["expected"]["phase_comparison"][0]["p"]),
    ] {
        let (g, w) = (g.as_f64().unwrap(), w.as_f64().unwrap());
        assert!((g - w).abs() <= 1e-9 * w.abs().max(1.0), "{path}: {g} vs {w}");
    }
    let file: Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(file, got, "results.json is what --json prints");

    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    for heading in [
        "## Phase I",
        "### Per subject per block",
        "### Shapiro-Wilk",
        "### Friedman across blocks",
        "### Wilcoxon signed-rank between blocks",
        "### Per object per block",
        "### Per object over all blocks",
        "### Tukey HSD",
        "## Phase I against Phase II (Figure 10)",
    ] {
        assert!(md.contains(heading), "results.md lacks {heading}");
    }
    // Block 1 of Phase I as M{IQR}, from the fixture.
    let b1 = &expected["expected"]["phases"][0]["blocks"][0];
    let cell = format!("{:.2}{{{:.2}}}", b1["median_s"].as_f64().unwrap(), b1["iqr_s"].as_f64().unwrap());
    assert!(md.contains(&cell), "results.md lacks {cell}");

    for stem in ["phase1_blocks", "phase1_objects_by_block", "phase1_objects", "phase2_blocks", "phase_comparison"] {
        let svg = std::fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains("TAT (s)"), "{stem}.svg has the unit on its axis");
        let png = std::fs::read(out.join(format!("{stem}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{stem}.png");
    }
    // The fixture's Phase I blocks differ significantly (Friedman p < 0.05 there): brackets drawn.
    let svg = std::fs::read_to_string(out.join("phase1_blocks.svg")).unwrap();
    assert!(svg.contains("<path"), "significance brackets");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn analyze_errors_name_the_file_line_and_column() {
    let dir = out_dir("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("trials.csv");
    let header = "subject,phase,block,trial,object,scene,tat_s,takeover_s,grasp_at_takeover,expected_grasp,success,recording,t_start_s,t_end_s";
    std::fs::write(&csv, format!("{header}\nS1,1,1,1,01,,8.0,,,palmar,true,,0,8\nS1,1,1,2,02,,fast,,,lateral,true,,9,17\n")).unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_dorsal"))
        .args(["analyze", csv.to_str().unwrap(), "--out", dir.join("out").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("trials.csv line 3, column tat_s: \"fast\" is not a number"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
