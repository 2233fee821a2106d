//! `dorsal_core::stats` against SciPy: the fixtures in `tests/fixtures/stats/` are written by
//! `tools/stats_fixtures.py` (SciPy 1.17.1, NumPy 2.4.6; the version is in each file's `meta`).
//!
//! Tolerances (all measured differences are far below them; `cargo test -- --nocapture` prints
//! the largest seen per test):
//! - statistics (median, quartiles, W, chi-square, signed-rank sums, q): 1e-9 relative;
//! - p-values: 1e-9 absolute, except Tukey HSD and the studentized range: 1e-8 absolute (SciPy
//!   integrates with `nquad` at `epsabs=1e-11` and reports `1 - cdf`);
//! - distribution functions: normal 1e-15 absolute and 1e-12 relative in the tails, chi-square
//!   survival 1e-12 relative.
//!
//! The brief's bound was 1e-6 (relative for statistics, absolute for p); these are tighter.
//!
//! Core has no JSON dependency, so this file carries a small JSON reader for its fixtures.

use dorsal_core::stats::describe::describe;
use dorsal_core::stats::distributions::{chi2_sf, normal_cdf, normal_sf};
use dorsal_core::stats::friedman::friedman;
use dorsal_core::stats::shapiro::shapiro_wilk;
use dorsal_core::stats::tukey::{StudentizedRangeParams, studentized_range_cdf, tukey_hsd};
use dorsal_core::stats::wilcoxon::{WilcoxonParams, wilcoxon_paired};

const STAT_REL: f64 = 1e-9;
const P_ABS: f64 = 1e-9;
const TUKEY_P_ABS: f64 = 1e-8;

mod json {
    //! Just enough JSON for the fixtures: objects, arrays, strings without escapes beyond the
    //! basic ones, numbers, booleans, null.

    #[derive(Debug, Clone, PartialEq)]
    pub enum Value {
        Null,
        Bool(bool),
        Num(f64),
        Str(String),
        Arr(Vec<Value>),
        Obj(Vec<(String, Value)>),
    }

    impl Value {
        pub fn get(&self, key: &str) -> &Value {
            match self {
                Value::Obj(fields) => {
                    fields.iter().find(|(k, _)| k == key).map(|(_, v)| v).unwrap_or_else(|| panic!("no key {key}"))
                }
                other => panic!("not an object looking up {key}: {other:?}"),
            }
        }
        pub fn f64(&self) -> f64 {
            match self {
                Value::Num(x) => *x,
                other => panic!("not a number: {other:?}"),
            }
        }
        pub fn opt_f64(&self) -> Option<f64> {
            match self {
                Value::Null => None,
                v => Some(v.f64()),
            }
        }
        pub fn arr(&self) -> &[Value] {
            match self {
                Value::Arr(items) => items,
                other => panic!("not an array: {other:?}"),
            }
        }
        pub fn str(&self) -> &str {
            match self {
                Value::Str(s) => s,
                other => panic!("not a string: {other:?}"),
            }
        }
        pub fn f64s(&self) -> Vec<f64> {
            self.arr().iter().map(Value::f64).collect()
        }
    }

    pub fn parse(text: &str) -> Value {
        let bytes = text.as_bytes();
        let mut pos = 0;
        let v = value(bytes, &mut pos);
        skip_ws(bytes, &mut pos);
        assert_eq!(pos, bytes.len(), "trailing characters");
        v
    }

    fn skip_ws(b: &[u8], pos: &mut usize) {
        while *pos < b.len() && b[*pos].is_ascii_whitespace() {
            *pos += 1;
        }
    }

    fn expect(b: &[u8], pos: &mut usize, lit: &str) {
        assert!(b[*pos..].starts_with(lit.as_bytes()), "expected {lit} at {}", *pos);
        *pos += lit.len();
    }

    fn value(b: &[u8], pos: &mut usize) -> Value {
        skip_ws(b, pos);
        match b[*pos] {
            b'{' => {
                *pos += 1;
                let mut fields = Vec::new();
                skip_ws(b, pos);
                if b[*pos] == b'}' {
                    *pos += 1;
                    return Value::Obj(fields);
                }
                loop {
                    skip_ws(b, pos);
                    let key = string(b, pos);
                    skip_ws(b, pos);
                    expect(b, pos, ":");
                    fields.push((key, value(b, pos)));
                    skip_ws(b, pos);
                    if b[*pos] == b',' {
                        *pos += 1;
                    } else {
                        expect(b, pos, "}");
                        return Value::Obj(fields);
                    }
                }
            }
            b'[' => {
                *pos += 1;
                let mut items = Vec::new();
                skip_ws(b, pos);
                if b[*pos] == b']' {
                    *pos += 1;
                    return Value::Arr(items);
                }
                loop {
                    items.push(value(b, pos));
                    skip_ws(b, pos);
                    if b[*pos] == b',' {
                        *pos += 1;
                    } else {
                        expect(b, pos, "]");
                        return Value::Arr(items);
                    }
                }
            }
            b'"' => Value::Str(string(b, pos)),
            b't' => {
                expect(b, pos, "true");
                Value::Bool(true)
            }
            b'f' => {
                expect(b, pos, "false");
                Value::Bool(false)
            }
            b'n' => {
                expect(b, pos, "null");
                Value::Null
            }
            _ => {
                let start = *pos;
                while *pos < b.len() && matches!(b[*pos], b'-' | b'+' | b'.' | b'e' | b'E' | b'0'..=b'9') {
                    *pos += 1;
                }
                let s = std::str::from_utf8(&b[start..*pos]).expect("ASCII number");
                Value::Num(s.parse().unwrap_or_else(|_| panic!("bad number {s:?}")))
            }
        }
    }

    fn string(b: &[u8], pos: &mut usize) -> String {
        expect(b, pos, "\"");
        let mut out = String::new();
        loop {
            let c = b[*pos];
            *pos += 1;
            match c {
                b'"' => return out,
                b'\\' => {
                    let e = b[*pos];
                    *pos += 1;
                    out.push(match e {
                        b'"' => '"',
                        b'\\' => '\\',
                        b'/' => '/',
                        b'n' => '\n',
                        b't' => '\t',
                        b'r' => '\r',
                        b'u' => {
                            let hex = std::str::from_utf8(&b[*pos..*pos + 4]).expect("ASCII escape");
                            *pos += 4;
                            char::from_u32(u32::from_str_radix(hex, 16).expect("hex escape")).expect("code point")
                        }
                        other => panic!("escape {other}"),
                    });
                }
                _ => {
                    // Re-decode multi-byte UTF-8 sequences.
                    let start = *pos - 1;
                    let len = match c {
                        0..=0x7f => 1,
                        0xc0..=0xdf => 2,
                        0xe0..=0xef => 3,
                        _ => 4,
                    };
                    out.push_str(std::str::from_utf8(&b[start..start + len]).expect("UTF-8"));
                    *pos = start + len;
                }
            }
        }
    }

    #[test]
    fn parses_nested_values() {
        let v = parse(r#"{"a": [1, -2.5e-3, null, true], "b": {"c": "x\"y"}}"#);
        assert_eq!(v.get("a").arr().len(), 4);
        assert!((v.get("a").arr()[1].f64() + 2.5e-3).abs() < 1e-18);
        assert_eq!(v.get("b").get("c").str(), "x\"y");
    }
}

use json::Value;

fn fixture(name: &str) -> Value {
    let path = format!("{}/tests/fixtures/stats/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let v = json::parse(&text);
    assert_eq!(v.get("meta").get("scipy").str(), "1.17.1", "{name} was made with another SciPy");
    v
}

/// Largest difference seen, for the printed report.
#[derive(Default)]
struct Worst {
    value: f64,
    case: String,
}

impl Worst {
    fn see(&mut self, diff: f64, case: &str) {
        if diff > self.value {
            self.value = diff;
            self.case = case.to_string();
        }
    }
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// Both `None`, or both present and within tolerance (`rel` relative or `abs` absolute).
fn check_opt(label: &str, got: Option<f64>, want: Option<f64>, rel: f64, abs: f64, worst: &mut Worst) {
    match (got, want) {
        (None, None) => {}
        (Some(g), Some(w)) => {
            // rel > 0: relative tolerance (abs only rescues values near zero); else absolute.
            let (diff, ok) = if rel > 0.0 {
                (relative(g, w), relative(g, w) <= rel || (g - w).abs() <= abs)
            } else {
                ((g - w).abs(), (g - w).abs() <= abs)
            };
            worst.see(diff, label);
            assert!(ok, "{label}: got {g:e}, SciPy {w:e} (diff {:e})", (g - w).abs());
        }
        _ => panic!("{label}: got {got:?}, SciPy {want:?}"),
    }
}

#[test]
fn distributions_match_scipy() {
    let fx = fixture("distributions.json");
    let mut worst_cdf = Worst::default();
    for c in fx.get("normal").arr() {
        let z = c.get("z").f64();
        let (cdf, sf) = (c.get("cdf").f64(), c.get("sf").f64());
        let label = format!("normal z={z}");
        for (got, want) in [(normal_cdf(z), cdf), (normal_sf(z), sf)] {
            let ok = (got - want).abs() <= 1e-15 || relative(got, want) <= 1e-12;
            worst_cdf.see(if want.abs() > 1e-3 { (got - want).abs() } else { relative(got, want) }, &label);
            assert!(ok, "{label}: {got:e} vs {want:e}");
        }
    }
    let mut worst_chi2 = Worst::default();
    for c in fx.get("chi2_sf").arr() {
        let (x, df, sf) = (c.get("x").f64(), c.get("df").f64(), c.get("sf").f64());
        let label = format!("chi2 x={x} df={df}");
        let got = chi2_sf(x, df);
        worst_chi2.see(relative(got, sf), &label);
        assert!(relative(got, sf) <= 1e-12 || (got - sf).abs() < 1e-300, "{label}: {got:e} vs {sf:e}");
    }
    let params = StudentizedRangeParams::default();
    let mut worst_q = Worst::default();
    let started = std::time::Instant::now();
    let cases = fx.get("studentized_range_cdf").arr();
    for c in cases {
        let (q, k, df, cdf) = (c.get("q").f64(), c.get("k").f64() as usize, c.get("df").f64(), c.get("cdf").f64());
        let label = format!("studentized range q={q} k={k} df={df}");
        let got = studentized_range_cdf(q, k, df, &params);
        worst_q.see((got - cdf).abs(), &label);
        assert!((got - cdf).abs() <= TUKEY_P_ABS, "{label}: {got} vs SciPy {cdf}");
    }
    println!("normal: worst {:e} ({})", worst_cdf.value, worst_cdf.case);
    println!("chi2 sf: worst relative {:e} ({})", worst_chi2.value, worst_chi2.case);
    println!(
        "studentized range cdf: worst |diff| {:e} ({}); {} points in {:?}",
        worst_q.value,
        worst_q.case,
        cases.len(),
        started.elapsed()
    );
}

#[test]
fn describe_matches_numpy() {
    let fx = fixture("describe.json");
    let mut worst = Worst::default();
    for c in fx.get("cases").arr() {
        let name = c.get("name").str();
        let s = describe(&c.get("values").f64s()).unwrap();
        for (field, got) in [("median", s.median), ("q1", s.q1), ("q3", s.q3), ("iqr", s.iqr)] {
            check_opt(&format!("{name} {field}"), Some(got), c.get(field).opt_f64(), STAT_REL, 1e-12, &mut worst);
        }
    }
    println!("describe: worst relative {:e} ({})", worst.value, worst.case);
}

#[test]
fn shapiro_matches_scipy() {
    let fx = fixture("shapiro.json");
    let (mut worst_w, mut worst_p) = (Worst::default(), Worst::default());
    for c in fx.get("cases").arr() {
        let name = c.get("name").str();
        let r = shapiro_wilk(&c.get("values").f64s()).unwrap();
        check_opt(&format!("{name} W"), r.w, c.get("w").opt_f64(), STAT_REL, 0.0, &mut worst_w);
        check_opt(&format!("{name} p"), r.p, c.get("p").opt_f64(), 0.0, P_ABS, &mut worst_p);
    }
    println!("shapiro: worst W relative {:e} ({}), worst p {:e} ({})", worst_w.value, worst_w.case, worst_p.value, worst_p.case);
}

#[test]
fn friedman_matches_scipy() {
    let fx = fixture("friedman.json");
    let (mut worst_s, mut worst_p) = (Worst::default(), Worst::default());
    for c in fx.get("cases").arr() {
        let name = c.get("name").str();
        let rows: Vec<Vec<f64>> = c.get("rows").arr().iter().map(Value::f64s).collect();
        let r = friedman(&rows).unwrap();
        check_opt(&format!("{name} statistic"), r.statistic, c.get("statistic").opt_f64(), STAT_REL, 1e-12, &mut worst_s);
        check_opt(&format!("{name} p"), r.p, c.get("p").opt_f64(), 0.0, P_ABS, &mut worst_p);
    }
    println!("friedman: worst statistic relative {:e} ({}), worst p {:e} ({})", worst_s.value, worst_s.case, worst_p.value, worst_p.case);
}

#[test]
fn wilcoxon_matches_scipy() {
    let fx = fixture("wilcoxon.json");
    let params = WilcoxonParams::default();
    let (mut worst_s, mut worst_p) = (Worst::default(), Worst::default());
    for c in fx.get("cases").arr() {
        let name = c.get("name").str();
        let r = wilcoxon_paired(&c.get("x").f64s(), &c.get("y").f64s(), &params).unwrap();
        let path = c.get("scipy_path").str();
        assert_eq!(format!("{:?}", r.method).to_lowercase(), path, "{name}: method");
        check_opt(&format!("{name} statistic"), Some(r.statistic), c.get("statistic").opt_f64(), STAT_REL, 1e-12, &mut worst_s);
        check_opt(&format!("{name} p"), r.p, c.get("p").opt_f64(), 0.0, P_ABS, &mut worst_p);
    }
    println!("wilcoxon: worst statistic relative {:e} ({}), worst p {:e} ({})", worst_s.value, worst_s.case, worst_p.value, worst_p.case);
}

#[test]
fn tukey_matches_scipy() {
    let fx = fixture("tukey.json");
    let params = StudentizedRangeParams::default();
    let (mut worst_s, mut worst_p) = (Worst::default(), Worst::default());
    let started = std::time::Instant::now();
    let mut pairs_n = 0;
    for c in fx.get("cases").arr() {
        let name = c.get("name").str();
        let groups: Vec<Vec<f64>> = c.get("groups").arr().iter().map(Value::f64s).collect();
        let r = tukey_hsd(&groups, &params).unwrap();
        let want = c.get("pairs").arr();
        assert_eq!(r.pairs.len(), want.len(), "{name}");
        for (got, w) in r.pairs.iter().zip(want) {
            assert_eq!((got.a, got.b), (w.get("a").f64() as usize, w.get("b").f64() as usize));
            let label = format!("{name} ({}, {})", got.a, got.b);
            check_opt(&format!("{label} mean difference"), Some(got.mean_difference), w.get("mean_difference").opt_f64(), STAT_REL, 1e-12, &mut worst_s);
            check_opt(&format!("{label} q"), got.statistic, w.get("statistic").opt_f64(), STAT_REL, 1e-12, &mut worst_s);
            check_opt(&format!("{label} p"), got.p, w.get("p").opt_f64(), 0.0, TUKEY_P_ABS, &mut worst_p);
            pairs_n += 1;
        }
    }
    println!(
        "tukey: worst statistic relative {:e} ({}), worst p {:e} ({}); {pairs_n} pairs in {:?}",
        worst_s.value,
        worst_s.case,
        worst_p.value,
        worst_p.case,
        started.elapsed()
    );
}
