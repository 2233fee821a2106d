//! The trial table CSV (`dorsal_drivers::trials`) and, through it, the analysis of paper 2.7
//! against the SciPy reference in `core/tests/fixtures/stats/analysis_expected.json`
//! (made by `tools/stats_fixtures.py`, SciPy 1.17.1).
//!
//! Analysis tolerances: p-values 1e-9 absolute (Tukey 1e-8), everything else 1e-9 relative.

// reason: test helpers, like the tests (clippy.toml), may panic: that is a failed test.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use dorsal_core::hand::GraspType;
use dorsal_core::stats::{AnalysisParams, ObjectId, TrialRecord, analyse};
use dorsal_drivers::trials::{COLUMNS, TrialsError, append_trial, format_trials, parse_trials, read_trials, write_trials};
use serde_json::Value;

/// A fresh directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("dorsal-trials-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
    fn path(&self, file: &str) -> PathBuf {
        self.0.join(file)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn sample(i: u32) -> TrialRecord {
    TrialRecord {
        subject: format!("S{:02}", i % 3 + 1),
        phase: 1 + i % 2,
        block: 1 + i % 5,
        trial: 1 + i,
        object: ObjectId::new((i % 16) as u8 + 1).unwrap(),
        scene: (i % 2 == 1).then(|| "B".to_string()),
        tat_s: 7.3 + f64::from(i) * 0.1,
        takeover_s: i.is_multiple_of(3).then_some(2.25 + f64::from(i)),
        grasp_at_takeover: i.is_multiple_of(3).then_some(GraspType::Lateral),
        expected_grasp: if i.is_multiple_of(4) { GraspType::Palmar } else { GraspType::Lateral },
        success: i % 5 != 4,
        recording: match i % 4 {
            0 => None,
            1 => Some(format!("rec/trial {i}.bag")),
            2 => Some("rec/with, comma and \"quotes\".bag".to_string()),
            _ => Some("rec/line\nbreak.bag".to_string()),
        },
        t_start_s: 100.0 * f64::from(i) + 0.1,
        t_end_s: 100.0 * f64::from(i) + 0.1 + 7.3 + f64::from(i) * 0.1,
    }
}

#[test]
fn write_then_read_is_identity() {
    let dir = TempDir::new("roundtrip");
    let path = dir.path("trials.csv");
    let trials: Vec<TrialRecord> = (0..12).map(sample).collect();
    write_trials(&path, &trials).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with(&(COLUMNS.join(",") + "\n")));
    assert!(text.contains("\"rec/with, comma and \"\"quotes\"\".bag\""), "{text}");
    assert_eq!(read_trials(&path).unwrap(), trials);
    // Replacing keeps nothing of the old table and leaves no temporary file behind.
    write_trials(&path, &trials[..2]).unwrap();
    assert_eq!(read_trials(&path).unwrap(), trials[..2].to_vec());
    assert_eq!(std::fs::read_dir(&dir.0).unwrap().count(), 1);
}

#[test]
fn append_writes_the_header_once_and_never_overwrites() {
    let dir = TempDir::new("append");
    let path = dir.path("trials.csv");
    append_trial(&path, &sample(0)).unwrap();
    let first = std::fs::read(&path).unwrap();
    append_trial(&path, &sample(1)).unwrap();
    append_trial(&path, &sample(2)).unwrap();
    let all = std::fs::read(&path).unwrap();
    assert!(all.starts_with(&first), "earlier bytes changed");
    let text = String::from_utf8(all).unwrap();
    assert_eq!(text.matches("subject,phase").count(), 1);
    assert_eq!(read_trials(&path).unwrap(), vec![sample(0), sample(1), sample(2)]);

    // A file whose last line has no line break gets one before the new row.
    let cut = text.trim_end_matches('\n').to_string();
    std::fs::write(&path, &cut).unwrap();
    append_trial(&path, &sample(3)).unwrap();
    assert_eq!(read_trials(&path).unwrap().len(), 4);

    // An empty file gets the header.
    let empty = dir.path("empty.csv");
    std::fs::write(&empty, "").unwrap();
    append_trial(&empty, &sample(4)).unwrap();
    assert_eq!(read_trials(&empty).unwrap(), vec![sample(4)]);

    // Another kind of file is left alone.
    let other = dir.path("notes.csv");
    std::fs::write(&other, "name,value\nx,1\n").unwrap();
    let e = append_trial(&other, &sample(0)).unwrap_err();
    assert!(e.to_string().contains("not a trial table"), "{e}");
    assert_eq!(std::fs::read_to_string(&other).unwrap(), "name,value\nx,1\n");
}

fn error_of(body: &str) -> String {
    let text = format!("{}\n{body}", COLUMNS.join(","));
    parse_trials(&text, "trials.csv").unwrap_err().to_string()
}

#[test]
fn errors_name_file_line_and_column() {
    let good = "S01,1,1,1,01,,8.2,,,palmar,true,,0,8.2";
    assert!(parse_trials(&format!("{}\n{good}\n", COLUMNS.join(",")), "trials.csv").is_ok());
    let rows = |bad: &str| format!("{good}\n{good}\n{good}\n{good}\n{good}\n{bad}\n");
    assert_eq!(
        error_of(&rows("S01,1,1,1,01,,x,,,palmar,true,,0,8.2")),
        "trials.csv line 7, column tat_s: \"x\" is not a number"
    );
    assert_eq!(error_of("S01,1,1,1,17,,8.2,,,palmar,true,,0,8.2"), "trials.csv line 2, column object: \"17\" is not an object 01..16");
    assert_eq!(error_of("S01,1,1,1,01,,8.2,,,fist,true,,0,8.2"), "trials.csv line 2, column expected_grasp: \"fist\" is not palmar or lateral");
    assert_eq!(error_of("S01,1,1,1,01,,8.2,,,palmar,yes,,0,8.2"), "trials.csv line 2, column success: \"yes\" is not true or false");
    assert_eq!(error_of("S01,0,1,1,01,,8.2,,,palmar,true,,0,8.2"), "trials.csv line 2, column phase: \"0\" must be at least 1");
    assert_eq!(error_of("S01,1,1,1,01,,NaN,,,palmar,true,,0,8.2"), "trials.csv line 2, column tat_s: \"NaN\" is not finite");
    assert_eq!(error_of("S01,1,1,1,01,,8.2,-1,,palmar,true,,0,8.2"), "trials.csv line 2, column takeover_s: \"-1\" must not be negative");
    assert_eq!(error_of("S01,1,1,1,01,,8.2,,,palmar,true,,9,8.2"), "trials.csv line 2, column t_end_s: \"8.2\" is before t_start_s 9");
    assert_eq!(error_of("S01,1,1,1,01,,8.2,,,palmar,true"), "trials.csv line 2: expected 14 fields, found 11");
    // A quoted line break moves the line count on.
    assert_eq!(
        error_of("S01,1,1,1,01,,8.2,,,palmar,true,\"a\nb\",0,8.2\nS01,1,1,1,01,,8.2,,,palmar,true,,0,z"),
        "trials.csv line 4, column t_end_s: \"z\" is not a number"
    );
    let bad_header = parse_trials("subject,phase\n", "trials.csv").unwrap_err().to_string();
    assert!(bad_header.starts_with("trials.csv line 1: expected header"), "{bad_header}");
    assert!(parse_trials("", "trials.csv").unwrap_err().to_string().contains("no header"));
    let missing = read_trials("/nonexistent/dir/trials.csv").unwrap_err();
    assert!(matches!(missing, TrialsError::Io { .. }) && missing.to_string().starts_with("/nonexistent/dir/trials.csv: "));
}

#[test]
fn invalid_records_are_not_written() {
    let dir = TempDir::new("invalid");
    let path = dir.path("trials.csv");
    let mut bad = sample(0);
    bad.tat_s = f64::NAN;
    let e = write_trials(&path, &[sample(1), bad.clone()]).unwrap_err();
    assert_eq!(e.to_string(), format!("{}: trial 1 (subject \"S01\"), column tat_s: NaN must be finite and not negative", path.display()));
    assert!(!path.exists());
    assert!(append_trial(&path, &bad).is_err());
    assert!(!path.exists() || std::fs::read_to_string(&path).unwrap().is_empty());
}

#[test]
fn format_is_rfc4180_with_round_trip_numbers() {
    let mut t = sample(0);
    t.tat_s = 0.1 + 0.2; // 0.30000000000000004: must survive
    let text = format_trials(&[t.clone()]);
    assert_eq!(parse_trials(&text, "x.csv").unwrap(), vec![t]);
    assert!(text.contains(",0.30000000000000004,"));
}

// ------------------------------------------------------------------ analysis against SciPy

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../core/tests/fixtures/stats")
}

/// Compares `got` with `want` recursively: every key of `want` must be in `got` (extra keys in
/// `got` are fine), numbers within tolerance, nulls where SciPy had none.
fn compare(path: &str, got: &Value, want: &Value, worst: &mut (f64, f64)) {
    match (got, want) {
        (Value::Object(g), Value::Object(w)) => {
            for (k, wv) in w {
                let gv = g.get(k).unwrap_or_else(|| panic!("{path}: missing key {k:?}"));
                compare(&format!("{path}.{k}"), gv, wv, worst);
            }
        }
        (Value::Array(g), Value::Array(w)) => {
            assert_eq!(g.len(), w.len(), "{path}: array length");
            for (i, (gv, wv)) in g.iter().zip(w).enumerate() {
                compare(&format!("{path}[{i}]"), gv, wv, worst);
            }
        }
        (Value::Number(g), Value::Number(w)) => {
            let (g, w) = (g.as_f64().unwrap(), w.as_f64().unwrap());
            let key = path.rsplit('.').next().unwrap_or("");
            if key == "p" || key == "p_bonferroni" {
                let tolerance = if path.contains("tukey") { 1e-8 } else { 1e-9 };
                worst.1 = worst.1.max((g - w).abs());
                assert!((g - w).abs() <= tolerance, "{path}: {g:e} vs SciPy {w:e}");
            } else {
                let rel = (g - w).abs() / w.abs().max(1e-300);
                worst.0 = worst.0.max(rel.min((g - w).abs()));
                assert!(rel <= 1e-9 || (g - w).abs() <= 1e-12, "{path}: {g:e} vs SciPy {w:e}");
            }
        }
        _ => assert_eq!(got, want, "{path}"),
    }
}

/// Reads `<stem>_trials.csv`, analyses it and compares with `<stem>_expected.json`.
fn analyse_fixture(stem: &str) -> (dorsal_core::stats::Analysis, Value) {
    let dir = fixture_dir();
    let trials = read_trials(dir.join(format!("{stem}_trials.csv"))).unwrap();
    let text = std::fs::read_to_string(dir.join(format!("{stem}_expected.json"))).unwrap();
    let fixture: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(fixture["meta"]["scipy"], "1.17.1");
    let started = std::time::Instant::now();
    let analysis = analyse(&trials, &AnalysisParams::default());
    let elapsed = started.elapsed();
    let got = serde_json::to_value(&analysis).unwrap();
    let mut worst = (0.0, 0.0);
    compare(stem, &got, &fixture["expected"], &mut worst);
    println!(
        "{stem}: {} trials, {} used; worst relative {:e}, worst |p diff| {:e}; analyse() took {elapsed:?}",
        analysis.trials_total, analysis.trials_used, worst.0, worst.1
    );
    (analysis, got)
}

#[test]
fn analysis_of_the_synthetic_table_matches_scipy() {
    let (analysis, got) = analyse_fixture("analysis");

    // The contract's field names, spelled out.
    let phase = &got["phases"][0];
    for key in ["phase", "blocks", "friedman_blocks", "wilcoxon_blocks", "objects", "tukey_objects"] {
        assert!(phase.get(key).is_some(), "phase lacks {key}");
    }
    for key in ["block", "median_s", "iqr_s"] {
        assert!(phase["blocks"][0].get(key).is_some(), "block lacks {key}");
    }
    for key in ["statistic", "p"] {
        assert!(phase["friedman_blocks"].get(key).is_some(), "friedman lacks {key}");
        assert!(got["phase_comparison"][0].get(key).is_some(), "phase comparison lacks {key}");
    }
    for key in ["a", "b", "statistic", "p", "p_bonferroni"] {
        assert!(phase["wilcoxon_blocks"][0].get(key).is_some(), "wilcoxon lacks {key}");
    }
    assert_eq!(phase["objects"][0]["object"], "01");
    assert_eq!((&phase["tukey_objects"][0]["a"], &phase["tukey_objects"][0]["b"]), (&Value::from("01"), &Value::from("02")));
    assert!(got["phase_comparison"][0].get("object").is_some());
    assert_eq!(got["phases"][0]["wilcoxon_blocks"].as_array().unwrap().len(), 10);
    assert_eq!(got["phase_comparison"].as_array().unwrap().len(), 10);

    // Subject S10 has no Phase I block 4: left out of that Friedman test, and said so.
    assert_eq!(phase["friedman_blocks"]["n_subjects"], 9);
    assert!(analysis.phases[0].notes.iter().any(|n| n.contains("S10 (missing block 4)")), "{:?}", analysis.phases[0].notes);
}

#[test]
fn analysis_of_degenerate_data_gives_nulls_like_the_reference() {
    let (analysis, got) = analyse_fixture("analysis_degenerate");
    let p1 = &got["phases"][0];
    // Two blocks: no Friedman test. Constant block-2 medians: no Shapiro-Wilk.
    assert_eq!((&p1["friedman_blocks"]["statistic"], &p1["friedman_blocks"]["p"]), (&Value::Null, &Value::Null));
    assert_eq!(p1["shapiro_blocks"][1]["w"], Value::Null);
    // Object 01 is 5.0 s everywhere: zero differences, statistic 0 and no p.
    assert_eq!(p1["object_block_tests"][0]["wilcoxon"][0]["statistic"], 0.0);
    assert_eq!(p1["object_block_tests"][0]["wilcoxon"][0]["p"], Value::Null);
    assert_eq!(got["phase_comparison"][0]["p"], Value::Null);
    // Phase II objects are constant over subjects: zero pooled variance, no Tukey p.
    assert_eq!(got["phases"][1]["tukey_objects"][0]["p"], Value::Null);
    let notes = analysis.phases.iter().flat_map(|p| &p.notes).cloned().collect::<Vec<_>>().join("\n");
    assert!(notes.contains("left out objects with fewer than 2 subjects: 03"), "{notes}");
    assert!(notes.contains("zero pooled variance"), "{notes}");
    assert!(analysis.notes.iter().any(|n| n.contains("3 unsuccessful")), "{:?}", analysis.notes);
}
