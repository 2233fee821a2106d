//! The trial table: one CSV row per trial of the experiment (paper 2.6), the input of the
//! analysis of paper 2.7 (`dorsal_core::stats::analyse`).
//!
//! Columns, in this order (header required):
//! `subject,phase,block,trial,object,scene,tat_s,takeover_s,grasp_at_takeover,expected_grasp,
//! success,recording,t_start_s,t_end_s`
//! - `object` is the Table 1 number with two digits (`01`..`16`); `scene` is empty in Phase I;
//! - `takeover_s`, `grasp_at_takeover`, `recording` are empty when there was none;
//! - grasps are `palmar` or `lateral`, `success` is `true` or `false`; times are seconds.
//!
//! The CSV dialect is RFC 4180: comma-separated, fields containing a comma, a double quote, a
//! line break or leading/trailing spaces are quoted, quotes inside doubled. Lines end with `\n`
//! (`\r\n` is read too); blank lines are skipped. Numbers are written in Rust's shortest
//! round-trip form, so a table read back is bit-identical.
//!
//! Errors name the file, line and column: `trials.csv line 7, column tat_s: "x" is not a number`.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use dorsal_core::hand::GraspType;
use dorsal_core::stats::{ObjectId, TrialRecord};

/// The header, in column order.
pub const COLUMNS: [&str; 14] = [
    "subject",
    "phase",
    "block",
    "trial",
    "object",
    "scene",
    "tat_s",
    "takeover_s",
    "grasp_at_takeover",
    "expected_grasp",
    "success",
    "recording",
    "t_start_s",
    "t_end_s",
];

/// Why a trial table could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum TrialsError {
    /// The file could not be opened, read or written.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The IO error.
        source: std::io::Error,
    },
    /// A whole line is wrong (header, number of fields, quoting).
    #[error("{file} line {line}: {message}")]
    Line {
        /// The file.
        file: String,
        /// 1-based line number (where the record starts).
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// One field does not parse or is out of range.
    #[error("{file} line {line}, column {column}: {message}")]
    Field {
        /// The file.
        file: String,
        /// 1-based line number.
        line: usize,
        /// Column name.
        column: &'static str,
        /// What is wrong, quoting the field.
        message: String,
    },
    /// A record given to be written is invalid (it could not be read back).
    #[error("{file}: trial {index} (subject {subject:?}), column {column}: {message}")]
    Record {
        /// The file.
        file: String,
        /// 0-based index of the record in the slice given.
        index: usize,
        /// Its subject.
        subject: String,
        /// Column name.
        column: &'static str,
        /// What is wrong.
        message: String,
    },
}

/// Reads a trial table.
pub fn read_trials(path: impl AsRef<Path>) -> Result<Vec<TrialRecord>, TrialsError> {
    let path = path.as_ref();
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| TrialsError::Io { file: file.clone(), source })?;
    parse_trials(&text, &file)
}

/// Parses a trial table from text; `file` names it in errors.
pub fn parse_trials(text: &str, file: &str) -> Result<Vec<TrialRecord>, TrialsError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let records = split_records(text, file)?;
    let mut iter = records.into_iter();
    let Some((header_line, header)) = iter.next() else {
        return Err(TrialsError::Line { file: file.to_string(), line: 1, message: "empty file, no header".into() });
    };
    check_header(&header, header_line, file)?;
    iter.map(|(line, fields)| parse_record(&fields, line, file)).collect()
}

/// The table as CSV text, header first.
pub fn format_trials(trials: &[TrialRecord]) -> String {
    let mut out = COLUMNS.join(",");
    out.push('\n');
    for t in trials {
        out.push_str(&format_row(t));
    }
    out
}

/// One record as a CSV line, `\n`-terminated.
pub fn format_row(t: &TrialRecord) -> String {
    let opt_num = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    let fields = [
        t.subject.clone(),
        t.phase.to_string(),
        t.block.to_string(),
        t.trial.to_string(),
        t.object.to_string(),
        t.scene.clone().unwrap_or_default(),
        t.tat_s.to_string(),
        opt_num(t.takeover_s),
        t.grasp_at_takeover.map(|g| g.name().to_string()).unwrap_or_default(),
        t.expected_grasp.name().to_string(),
        t.success.to_string(),
        t.recording.clone().unwrap_or_default(),
        t.t_start_s.to_string(),
        t.t_end_s.to_string(),
    ];
    let mut line = fields.iter().map(|f| quote(f)).collect::<Vec<_>>().join(",");
    line.push('\n');
    line
}

/// Writes a whole table to `path`, replacing the file if it exists. The table is written to a
/// sibling temporary file first and renamed over `path`, so a failure leaves the old file.
/// Every record is checked first: nothing is written if one could not be read back.
pub fn write_trials(path: impl AsRef<Path>, trials: &[TrialRecord]) -> Result<(), TrialsError> {
    let path = path.as_ref();
    let file = path.display().to_string();
    for (index, t) in trials.iter().enumerate() {
        validate(t, index, &file)?;
    }
    let io = |source| TrialsError::Io { file: file.clone(), source };
    let tmp = temporary_sibling(path);
    std::fs::write(&tmp, format_trials(trials)).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        TrialsError::Io { file: file.clone(), source }
    })
}

/// Appends one trial to `path`, never overwriting: a new or empty file gets the header first;
/// an existing file must start with the expected header. A missing final line break is added
/// before the row.
pub fn append_trial(path: impl AsRef<Path>, trial: &TrialRecord) -> Result<(), TrialsError> {
    let path = path.as_ref();
    let file = path.display().to_string();
    validate(trial, 0, &file)?;
    let io = |source| TrialsError::Io { file: file.clone(), source };
    let mut f = std::fs::OpenOptions::new().read(true).append(true).create(true).open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    let mut out = String::new();
    if len == 0 {
        out.push_str(&COLUMNS.join(","));
        out.push('\n');
    } else {
        let mut first = Vec::new();
        f.seek(SeekFrom::Start(0)).map_err(io)?;
        (&mut f).take(4096).read_to_end(&mut first).map_err(io)?;
        let first = String::from_utf8_lossy(&first);
        let first = first.strip_prefix('\u{feff}').unwrap_or(&first);
        let header = first.lines().next().unwrap_or("").trim_end_matches('\r');
        if header != COLUMNS.join(",") {
            return Err(TrialsError::Line {
                file,
                line: 1,
                message: format!("not a trial table (header {header:?}); nothing appended"),
            });
        }
        f.seek(SeekFrom::Start(len - 1)).map_err(io)?;
        let mut last = [0u8; 1];
        f.read_exact(&mut last).map_err(io)?;
        if last[0] != b'\n' {
            out.push('\n');
        }
    }
    out.push_str(&format_row(trial));
    f.write_all(out.as_bytes()).map_err(io)?;
    f.flush().map_err(io)
}

/// `path` with `.tmp-<pid>` appended to its file name.
fn temporary_sibling(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(format!(".tmp-{}", std::process::id()));
    path.with_file_name(name)
}

/// A field quoted when it must be.
fn quote(field: &str) -> String {
    let needs = field.contains([',', '"', '\n', '\r']) || field.starts_with(' ') || field.ends_with(' ');
    if needs { format!("\"{}\"", field.replace('"', "\"\"")) } else { field.to_string() }
}

/// Splits CSV text into records `(first line number, fields)`, skipping blank lines.
fn split_records(text: &str, file: &str) -> Result<Vec<(usize, Vec<String>)>, TrialsError> {
    let mut records = Vec::new();
    let mut fields: Vec<String> = Vec::new();
    let mut field = String::new();
    let mut line = 1;
    let mut record_line = 1;
    // Whether the current line has any content (a blank line has none) and whether the next
    // character starts a field (where a quote opens a quoted field).
    let mut in_record = false;
    let mut field_start = true;
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if field_start => {
                in_record = true;
                field_start = false;
                let quote_line = line;
                loop {
                    match chars.next() {
                        Some('"') if chars.peek() == Some(&'"') => {
                            chars.next();
                            field.push('"');
                        }
                        Some('"') => break,
                        Some(ch) => {
                            if ch == '\n' {
                                line += 1;
                            }
                            field.push(ch);
                        }
                        None => {
                            return Err(TrialsError::Line {
                                file: file.to_string(),
                                line: quote_line,
                                message: "quoted field is not closed".into(),
                            });
                        }
                    }
                }
                if let Some(&next) = chars.peek()
                    && !matches!(next, ',' | '\n' | '\r')
                {
                    return Err(TrialsError::Line {
                        file: file.to_string(),
                        line,
                        message: format!("unexpected {next:?} after a closing quote"),
                    });
                }
            }
            ',' => {
                in_record = true;
                field_start = true;
                fields.push(std::mem::take(&mut field));
            }
            '\r' if chars.peek() == Some(&'\n') => {}
            '\n' => {
                if in_record {
                    fields.push(std::mem::take(&mut field));
                    records.push((record_line, std::mem::take(&mut fields)));
                }
                in_record = false;
                field_start = true;
                line += 1;
                record_line = line;
            }
            other => {
                in_record = true;
                field_start = false;
                field.push(other);
            }
        }
    }
    if in_record {
        fields.push(field);
        records.push((record_line, fields));
    }
    Ok(records)
}

fn check_header(header: &[String], line: usize, file: &str) -> Result<(), TrialsError> {
    if header.iter().map(String::as_str).eq(COLUMNS) {
        return Ok(());
    }
    Err(TrialsError::Line {
        file: file.to_string(),
        line,
        message: format!("expected header {:?}, found {:?}", COLUMNS.join(","), header.join(",")),
    })
}

/// Field accessors for one record, building errors with file, line and column.
struct Row<'a> {
    fields: &'a [String],
    line: usize,
    file: &'a str,
}

impl Row<'_> {
    fn raw(&self, column: usize) -> &str {
        &self.fields[column]
    }

    fn error(&self, column: usize, message: String) -> TrialsError {
        TrialsError::Field { file: self.file.to_string(), line: self.line, column: COLUMNS[column], message }
    }

    fn count(&self, column: usize) -> Result<u32, TrialsError> {
        let s = self.raw(column).trim();
        let v: u32 = s.parse().map_err(|_| self.error(column, format!("{s:?} is not a whole number")))?;
        if v == 0 {
            return Err(self.error(column, format!("{s:?} must be at least 1")));
        }
        Ok(v)
    }

    fn seconds(&self, column: usize) -> Result<f64, TrialsError> {
        let s = self.raw(column).trim();
        let v: f64 = s.parse().map_err(|_| self.error(column, format!("{s:?} is not a number")))?;
        if !v.is_finite() {
            return Err(self.error(column, format!("{s:?} is not finite")));
        }
        Ok(v)
    }

    fn duration(&self, column: usize) -> Result<f64, TrialsError> {
        let v = self.seconds(column)?;
        if v < 0.0 {
            return Err(self.error(column, format!("{:?} must not be negative", self.raw(column).trim())));
        }
        Ok(v)
    }

    fn optional<T>(&self, column: usize, parse: impl Fn(usize) -> Result<T, TrialsError>) -> Result<Option<T>, TrialsError> {
        if self.raw(column).trim().is_empty() { Ok(None) } else { parse(column).map(Some) }
    }

    fn grasp(&self, column: usize) -> Result<GraspType, TrialsError> {
        let s = self.raw(column).trim();
        GraspType::parse(s).ok_or_else(|| self.error(column, format!("{s:?} is not palmar or lateral")))
    }

    fn text(&self, column: usize) -> Option<String> {
        let s = self.raw(column);
        (!s.is_empty()).then(|| s.to_string())
    }
}

fn parse_record(fields: &[String], line: usize, file: &str) -> Result<TrialRecord, TrialsError> {
    if fields.len() != COLUMNS.len() {
        return Err(TrialsError::Line {
            file: file.to_string(),
            line,
            message: format!("expected {} fields, found {}", COLUMNS.len(), fields.len()),
        });
    }
    let row = Row { fields, line, file };
    let subject = row.raw(0).trim().to_string();
    if subject.is_empty() {
        return Err(row.error(0, "subject is empty".into()));
    }
    let object_raw = row.raw(4).trim();
    let object =
        ObjectId::parse(object_raw).ok_or_else(|| row.error(4, format!("{object_raw:?} is not an object 01..16")))?;
    let success = match row.raw(10).trim() {
        "true" => true,
        "false" => false,
        other => return Err(row.error(10, format!("{other:?} is not true or false"))),
    };
    let t_start_s = row.seconds(12)?;
    let t_end_s = row.seconds(13)?;
    if t_end_s < t_start_s {
        return Err(row.error(13, format!("{:?} is before t_start_s {t_start_s}", row.raw(13).trim())));
    }
    Ok(TrialRecord {
        subject,
        phase: row.count(1)?,
        block: row.count(2)?,
        trial: row.count(3)?,
        object,
        scene: row.text(5),
        tat_s: row.duration(6)?,
        takeover_s: row.optional(7, |c| row.duration(c))?,
        grasp_at_takeover: row.optional(8, |c| row.grasp(c))?,
        expected_grasp: row.grasp(9)?,
        success,
        recording: row.text(11),
        t_start_s,
        t_end_s,
    })
}

/// Checks a record would read back as itself; the error names the column.
fn validate(t: &TrialRecord, index: usize, file: &str) -> Result<(), TrialsError> {
    let err = |column: &'static str, message: String| TrialsError::Record {
        file: file.to_string(),
        index,
        subject: t.subject.clone(),
        column,
        message,
    };
    if t.subject.trim().is_empty() || t.subject.trim() != t.subject {
        return Err(err("subject", "must be non-empty without surrounding spaces".into()));
    }
    for (column, v) in [("phase", t.phase), ("block", t.block), ("trial", t.trial)] {
        if v == 0 {
            return Err(err(column, "must be at least 1".into()));
        }
    }
    for (column, v) in [("tat_s", Some(t.tat_s)), ("takeover_s", t.takeover_s)] {
        if let Some(v) = v
            && (!v.is_finite() || v < 0.0)
        {
            return Err(err(column, format!("{v} must be finite and not negative")));
        }
    }
    for (column, v) in [("t_start_s", t.t_start_s), ("t_end_s", t.t_end_s)] {
        if !v.is_finite() {
            return Err(err(column, format!("{v} is not finite")));
        }
    }
    if t.t_end_s < t.t_start_s {
        return Err(err("t_end_s", format!("{} is before t_start_s {}", t.t_end_s, t.t_start_s)));
    }
    for (column, v) in [("scene", &t.scene), ("recording", &t.recording)] {
        if v.as_deref() == Some("") {
            return Err(err(column, "empty text must be None".into()));
        }
    }
    if t.scene.as_deref().is_some_and(|s| s.trim() != s) {
        return Err(err("scene", "must not have surrounding spaces".into()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_quoted_fields() {
        let r = split_records("a,\"b,\"\"c\"\"\",\n\n\"x\ny\",,\"\"\r\nlast", "t.csv").unwrap();
        assert_eq!(r[0], (1, vec!["a".to_string(), "b,\"c\"".to_string(), String::new()]));
        assert_eq!(r[1], (3, vec!["x\ny".to_string(), String::new(), String::new()]));
        assert_eq!(r[2], (5, vec!["last".to_string()]));
        assert_eq!(r.len(), 3);
    }

    #[test]
    fn bad_quoting_is_reported_with_its_line() {
        let e = split_records("a\n\"open,\n", "t.csv").unwrap_err().to_string();
        assert_eq!(e, "t.csv line 2: quoted field is not closed");
        let e = split_records("a\n\"x\"y\n", "t.csv").unwrap_err().to_string();
        assert_eq!(e, "t.csv line 2: unexpected 'y' after a closing quote");
    }

    #[test]
    fn quotes_only_when_needed() {
        assert_eq!(quote("plain"), "plain");
        assert_eq!(quote("a,b"), "\"a,b\"");
        assert_eq!(quote("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(quote(" lead"), "\" lead\"");
    }
}
