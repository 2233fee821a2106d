//! The paper's analysis of the trial table (section 2.7), on per-subject medians.
//!
//! Only successful trials with a finite TAT enter. For each phase:
//! - **Blocks** (assessment 1, Figures 8A/9A): each subject's median TAT per block; per block the
//!   median and IQR of those medians over subjects (`M{IQR}`); Shapiro-Wilk on them; a Friedman
//!   test over subjects x blocks (subjects missing a block are left out of it, and a note says
//!   so); Wilcoxon signed-rank tests for every pair of blocks, paired by subject, with
//!   Bonferroni correction `p_bonferroni = min(1, p · pairs)` over the `C(blocks, 2)` pairs.
//! - **Objects per block** (assessment 2, Figures 8B/9B): each subject's median per object per
//!   block; median and IQR per object and block; per object the same Friedman and Wilcoxon tests
//!   across blocks.
//! - **Objects** (assessment 3, Figures 8C/9C): each subject's median per object over all blocks;
//!   median and IQR per object; Tukey's HSD across objects with those medians as observations
//!   (objects with fewer than two subjects are left out, with a note).
//!
//! Across phases (Figure 10): for each object present in the two lowest-numbered phases, a
//! Wilcoxon test of the per-subject medians of the first against the second, paired by subject.
//!
//! Undefined values are `None` (JSON `null`), never NaN: a test with too few subjects, constant
//! data, or no non-zero differences.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use super::describe::{Summary, describe, median};
use super::friedman::friedman;
use super::shapiro::shapiro_wilk;
use super::trial::{ObjectId, TrialRecord};
use super::tukey::{StudentizedRangeParams, tukey_hsd};
use super::wilcoxon::{WilcoxonParams, wilcoxon_paired};

/// Settings of the analysis: those of its tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AnalysisParams {
    /// Wilcoxon signed-rank p-value rules (default: SciPy 1.17 `method="auto"`).
    pub wilcoxon: WilcoxonParams,
    /// Studentized range quadrature for Tukey's HSD.
    pub studentized_range: StudentizedRangeParams,
}

/// Median and IQR of per-subject medians in one block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BlockSummary {
    /// Block number.
    pub block: u32,
    /// Median over subjects of each subject's median TAT, seconds.
    pub median_s: f64,
    /// Interquartile range of the same, seconds.
    pub iqr_s: f64,
    /// First quartile, seconds.
    pub q1_s: f64,
    /// Third quartile, seconds.
    pub q3_s: f64,
    /// Number of subjects with a successful trial in the block.
    pub n_subjects: usize,
}

/// A Friedman test over subjects x blocks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FriedmanResult {
    /// Tie-corrected chi-square; `None` when undefined.
    pub statistic: Option<f64>,
    /// p-value (chi-square, `k - 1` df); `None` when undefined.
    pub p: Option<f64>,
    /// Subjects with every block (those the test used).
    pub n_subjects: usize,
    /// Number of blocks.
    pub k: usize,
}

/// A Wilcoxon signed-rank test of two blocks, paired by subject.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BlockPairTest {
    /// First block.
    pub a: u32,
    /// Second block (`a < b`); differences are `a - b`.
    pub b: u32,
    /// `min(W+, W-)`; `None` when no subject has both blocks.
    pub statistic: Option<f64>,
    /// Two-sided p-value; `None` when undefined.
    pub p: Option<f64>,
    /// `min(1, p · pairs)`.
    pub p_bonferroni: Option<f64>,
    /// Subjects with both blocks.
    pub n_subjects: usize,
}

/// Median and IQR of per-subject medians for one object over all blocks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectSummary {
    /// Object.
    pub object: ObjectId,
    /// Median over subjects, seconds.
    pub median_s: f64,
    /// Interquartile range, seconds.
    pub iqr_s: f64,
    /// First quartile, seconds.
    pub q1_s: f64,
    /// Third quartile, seconds.
    pub q3_s: f64,
    /// Number of subjects.
    pub n_subjects: usize,
    /// Each subject's median over all blocks, in subject order (the Figure 8C/9C box plot's
    /// points, and Tukey's observations), seconds.
    pub values_s: Vec<f64>,
}

/// One pair of objects in Tukey's HSD.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectPairTest {
    /// First object.
    pub a: ObjectId,
    /// Second object (`a < b`).
    pub b: ObjectId,
    /// `P(Q >= q)`; `None` when undefined (zero pooled variance).
    pub p: Option<f64>,
    /// Studentized range statistic `q`; `None` when undefined.
    pub statistic: Option<f64>,
    /// Difference of the means of per-subject medians, `a - b`, seconds.
    pub mean_difference_s: f64,
}

/// Shapiro-Wilk on the per-subject medians of one block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShapiroBlock {
    /// Block.
    pub block: u32,
    /// `W`; `None` with fewer than 3 subjects or constant medians.
    pub w: Option<f64>,
    /// p-value; `None` when `w` is.
    pub p: Option<f64>,
    /// Number of subjects.
    pub n_subjects: usize,
}

/// One subject's median TAT in one block (the points of the Figure 8A/9A box plots).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SubjectBlockMedian {
    /// Subject.
    pub subject: String,
    /// Block.
    pub block: u32,
    /// Median TAT, seconds.
    pub median_s: f64,
}

/// Median and IQR over subjects for one object in one block (Figure 8B/9B box plots).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectBlockSummary {
    /// Object.
    pub object: ObjectId,
    /// Block.
    pub block: u32,
    /// Median over subjects of each subject's median, seconds.
    pub median_s: f64,
    /// Interquartile range, seconds.
    pub iqr_s: f64,
    /// First quartile, seconds.
    pub q1_s: f64,
    /// Third quartile, seconds.
    pub q3_s: f64,
    /// Number of subjects.
    pub n_subjects: usize,
    /// Each subject's median, in subject order (the box plot's points), seconds.
    pub values_s: Vec<f64>,
}

/// Tests across blocks for one object (assessment 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectBlockTests {
    /// Object.
    pub object: ObjectId,
    /// Friedman over subjects x blocks for this object.
    pub friedman: FriedmanResult,
    /// Wilcoxon for every pair of blocks, Bonferroni over the pairs.
    pub wilcoxon: Vec<BlockPairTest>,
}

/// Everything computed for one phase.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseAnalysis {
    /// Phase number.
    pub phase: u32,
    /// Per block `M{IQR}` of per-subject medians.
    pub blocks: Vec<BlockSummary>,
    /// Friedman over subjects x blocks.
    pub friedman_blocks: FriedmanResult,
    /// Wilcoxon for every pair of blocks.
    pub wilcoxon_blocks: Vec<BlockPairTest>,
    /// Per object `M{IQR}` of per-subject medians over all blocks.
    pub objects: Vec<ObjectSummary>,
    /// Tukey's HSD across objects.
    pub tukey_objects: Vec<ObjectPairTest>,
    /// Shapiro-Wilk per block.
    pub shapiro_blocks: Vec<ShapiroBlock>,
    /// Every subject's median per block.
    pub subject_blocks: Vec<SubjectBlockMedian>,
    /// Per object per block `M{IQR}`.
    pub object_blocks: Vec<ObjectBlockSummary>,
    /// Per object Friedman and Wilcoxon across blocks.
    pub object_block_tests: Vec<ObjectBlockTests>,
    /// What was left out and why.
    pub notes: Vec<String>,
}

/// Wilcoxon test of one object's per-subject medians between two phases.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseComparison {
    /// Object.
    pub object: ObjectId,
    /// `min(W+, W-)` of first-phase minus second-phase medians; `None` without paired subjects.
    pub statistic: Option<f64>,
    /// Two-sided p-value; `None` when undefined.
    pub p: Option<f64>,
    /// Subjects with the object in both phases.
    pub n_subjects: usize,
    /// The phases compared.
    pub phases: [u32; 2],
}

/// The whole analysis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Analysis {
    /// Per phase, ascending.
    pub phases: Vec<PhaseAnalysis>,
    /// Objects of both phases compared.
    pub phase_comparison: Vec<PhaseComparison>,
    /// Trials counted, used, and left out.
    pub trials_total: usize,
    /// Trials that entered the statistics (successful, finite TAT).
    pub trials_used: usize,
    /// Notes on left-out trials and on the phase comparison.
    pub notes: Vec<String>,
}

/// Per-subject medians keyed by a grouping (block, object, or (object, block)).
type SubjectMedians<K> = BTreeMap<K, BTreeMap<String, f64>>;

/// Median TAT per (key, subject) over the given trials.
fn subject_medians<K: Ord + Clone>(trials: &[&TrialRecord], key: impl Fn(&TrialRecord) -> K) -> SubjectMedians<K> {
    let mut grouped: BTreeMap<K, BTreeMap<String, Vec<f64>>> = BTreeMap::new();
    for t in trials {
        grouped.entry(key(t)).or_default().entry(t.subject.clone()).or_default().push(t.tat_s);
    }
    grouped
        .into_iter()
        .map(|(k, subjects)| {
            let medians =
                subjects.into_iter().filter_map(|(s, v)| median(&v).ok().map(|m| (s, m))).collect();
            (k, medians)
        })
        .collect()
}

/// Median, quartiles and IQR of each group's per-subject medians, in key order, with the
/// medians themselves (in subject order). Groups without a value are skipped (`describe` needs
/// one; `subject_medians` never makes an empty group).
fn summaries<K: Ord + Copy>(groups: &SubjectMedians<K>) -> impl Iterator<Item = (K, Summary, Vec<f64>)> + '_ {
    groups.iter().filter_map(|(&key, subjects)| {
        let values: Vec<f64> = subjects.values().copied().collect();
        describe(&values).ok().map(|s| (key, s, values))
    })
}

/// Friedman over subjects x `blocks`, subjects with every block; notes name those left out.
fn friedman_over_blocks(
    by_block: &BTreeMap<u32, BTreeMap<String, f64>>,
    label: &str,
    notes: &mut Vec<String>,
) -> FriedmanResult {
    let blocks: Vec<u32> = by_block.keys().copied().collect();
    let subjects: BTreeSet<&String> = by_block.values().flat_map(|m| m.keys()).collect();
    let mut rows = Vec::new();
    let mut left_out = Vec::new();
    for s in &subjects {
        let row: Option<Vec<f64>> = blocks.iter().map(|b| by_block[b].get(*s).copied()).collect();
        match row {
            Some(r) => rows.push(r),
            None => {
                let missing: Vec<String> =
                    blocks.iter().filter(|b| !by_block[b].contains_key(*s)).map(u32::to_string).collect();
                left_out.push(format!("{s} (missing block {})", missing.join(", ")));
            }
        }
    }
    if !left_out.is_empty() {
        notes.push(format!("{label}: Friedman over blocks left out {}", left_out.join("; ")));
    }
    let mut result = FriedmanResult { statistic: None, p: None, n_subjects: rows.len(), k: blocks.len() };
    match friedman(&rows) {
        Ok(f) => {
            result.statistic = f.statistic;
            result.p = f.p;
            if f.statistic.is_none() {
                notes.push(format!("{label}: Friedman undefined (every subject's medians tie)"));
            }
        }
        Err(e) => notes.push(format!("{label}: Friedman not computed ({e})")),
    }
    result
}

/// Wilcoxon for every pair of blocks, paired by subject, Bonferroni over the pairs.
fn wilcoxon_over_block_pairs(
    by_block: &BTreeMap<u32, BTreeMap<String, f64>>,
    params: &WilcoxonParams,
) -> Vec<BlockPairTest> {
    let blocks: Vec<u32> = by_block.keys().copied().collect();
    let pairs = blocks.len() * blocks.len().saturating_sub(1) / 2;
    let mut out = Vec::with_capacity(pairs);
    for (i, &a) in blocks.iter().enumerate() {
        for &b in &blocks[i + 1..] {
            let (x, y): (Vec<f64>, Vec<f64>) = by_block[&a]
                .iter()
                .filter_map(|(s, va)| by_block[&b].get(s).map(|vb| (*va, *vb)))
                .unzip();
            let test = wilcoxon_paired(&x, &y, params).ok();
            let p = test.and_then(|t| t.p);
            out.push(BlockPairTest {
                a,
                b,
                statistic: test.map(|t| t.statistic),
                p,
                p_bonferroni: p.map(|p| (p * pairs as f64).min(1.0)),
                n_subjects: x.len(),
            });
        }
    }
    out
}

/// Analysis of one phase's used trials.
fn analyse_phase(phase: u32, trials: &[&TrialRecord], params: &AnalysisParams) -> PhaseAnalysis {
    let mut notes = Vec::new();
    let label = format!("phase {phase}");
    let by_block = subject_medians(trials, |t| t.block);
    let by_object = subject_medians(trials, |t| t.object);
    let by_object_block = subject_medians(trials, |t| (t.object, t.block));

    let blocks: Vec<BlockSummary> = summaries(&by_block)
        .map(|(block, s, _)| BlockSummary {
            block,
            median_s: s.median,
            iqr_s: s.iqr,
            q1_s: s.q1,
            q3_s: s.q3,
            n_subjects: s.n,
        })
        .collect();
    let mut shapiro_blocks = Vec::new();
    let mut subject_blocks = Vec::new();
    for (&block, subjects) in &by_block {
        let values: Vec<f64> = subjects.values().copied().collect();
        let sw = shapiro_wilk(&values).ok();
        shapiro_blocks.push(ShapiroBlock {
            block,
            w: sw.and_then(|r| r.w),
            p: sw.and_then(|r| r.p),
            n_subjects: values.len(),
        });
        for (subject, &m) in subjects {
            subject_blocks.push(SubjectBlockMedian { subject: subject.clone(), block, median_s: m });
        }
    }
    subject_blocks.sort_by(|a, b| a.subject.cmp(&b.subject).then(a.block.cmp(&b.block)));

    let friedman_blocks = friedman_over_blocks(&by_block, &label, &mut notes);
    let wilcoxon_blocks = wilcoxon_over_block_pairs(&by_block, &params.wilcoxon);

    let objects: Vec<ObjectSummary> = summaries(&by_object)
        .map(|(object, s, values)| ObjectSummary {
            object,
            median_s: s.median,
            iqr_s: s.iqr,
            q1_s: s.q1,
            q3_s: s.q3,
            n_subjects: s.n,
            values_s: values,
        })
        .collect();

    let (tested, too_small): (Vec<_>, Vec<_>) = by_object.iter().partition(|(_, subjects)| subjects.len() >= 2);
    if !too_small.is_empty() {
        let names: Vec<String> = too_small.iter().map(|(o, _)| o.to_string()).collect();
        notes.push(format!("{label}: Tukey HSD left out objects with fewer than 2 subjects: {}", names.join(", ")));
    }
    let ids: Vec<ObjectId> = tested.iter().map(|(o, _)| **o).collect();
    let groups: Vec<Vec<f64>> = tested.iter().map(|(_, s)| s.values().copied().collect()).collect();
    let mut tukey_objects = Vec::new();
    match tukey_hsd(&groups, &params.studentized_range) {
        Ok(t) => {
            if t.pairs.iter().any(|p| p.p.is_none()) {
                notes.push(format!("{label}: Tukey HSD undefined (zero pooled variance)"));
            }
            tukey_objects = t
                .pairs
                .iter()
                .map(|p| ObjectPairTest {
                    a: ids[p.a],
                    b: ids[p.b],
                    p: p.p,
                    statistic: p.statistic,
                    mean_difference_s: p.mean_difference,
                })
                .collect();
        }
        Err(e) => notes.push(format!("{label}: Tukey HSD not computed ({e})")),
    }

    let object_blocks: Vec<ObjectBlockSummary> = summaries(&by_object_block)
        .map(|((object, block), s, values)| ObjectBlockSummary {
            object,
            block,
            median_s: s.median,
            iqr_s: s.iqr,
            q1_s: s.q1,
            q3_s: s.q3,
            n_subjects: s.n,
            values_s: values,
        })
        .collect();
    let mut object_block_tests = Vec::new();
    for &object in by_object.keys() {
        let per_block: BTreeMap<u32, BTreeMap<String, f64>> = by_object_block
            .range((object, u32::MIN)..=(object, u32::MAX))
            .map(|(&(_, block), subjects)| (block, subjects.clone()))
            .collect();
        let friedman = friedman_over_blocks(&per_block, &format!("{label} object {object}"), &mut notes);
        let wilcoxon = wilcoxon_over_block_pairs(&per_block, &params.wilcoxon);
        object_block_tests.push(ObjectBlockTests { object, friedman, wilcoxon });
    }

    PhaseAnalysis {
        phase,
        blocks,
        friedman_blocks,
        wilcoxon_blocks,
        objects,
        tukey_objects,
        shapiro_blocks,
        subject_blocks,
        object_blocks,
        object_block_tests,
        notes,
    }
}

/// Runs the paper's analysis (section 2.7) on a trial table.
pub fn analyse(trials: &[TrialRecord], params: &AnalysisParams) -> Analysis {
    let mut notes = Vec::new();
    let failed = trials.iter().filter(|t| !t.success).count();
    let non_finite = trials.iter().filter(|t| t.success && !t.tat_s.is_finite()).count();
    if failed > 0 {
        notes.push(format!("{failed} unsuccessful trial(s) left out"));
    }
    if non_finite > 0 {
        notes.push(format!("{non_finite} successful trial(s) with a non-finite TAT left out"));
    }
    let used: Vec<&TrialRecord> = trials.iter().filter(|t| t.success && t.tat_s.is_finite()).collect();
    let mut by_phase: BTreeMap<u32, Vec<&TrialRecord>> = BTreeMap::new();
    for t in &used {
        by_phase.entry(t.phase).or_default().push(t);
    }
    let phases: Vec<PhaseAnalysis> = by_phase.iter().map(|(&p, ts)| analyse_phase(p, ts, params)).collect();

    let mut phase_comparison = Vec::new();
    let phase_numbers: Vec<u32> = by_phase.keys().copied().collect();
    if let [first, second, ..] = phase_numbers[..] {
        let a = subject_medians(&by_phase[&first], |t| t.object);
        let b = subject_medians(&by_phase[&second], |t| t.object);
        for (object, subjects_a) in &a {
            let Some(subjects_b) = b.get(object) else { continue };
            let (x, y): (Vec<f64>, Vec<f64>) =
                subjects_a.iter().filter_map(|(s, va)| subjects_b.get(s).map(|vb| (*va, *vb))).unzip();
            let test = wilcoxon_paired(&x, &y, &params.wilcoxon).ok();
            phase_comparison.push(PhaseComparison {
                object: *object,
                statistic: test.map(|t| t.statistic),
                p: test.and_then(|t| t.p),
                n_subjects: x.len(),
                phases: [first, second],
            });
        }
        if phase_numbers.len() > 2 {
            notes.push(format!("phase comparison uses phases {first} and {second} only"));
        }
    } else {
        notes.push("phase comparison needs two phases".to_string());
    }
    Analysis { phases, phase_comparison, trials_total: trials.len(), trials_used: used.len(), notes }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // reason: the values compared exactly are exact (small integers, 0, 1).
mod tests {
    use super::*;
    use crate::hand::GraspType;

    fn trial(subject: &str, phase: u32, block: u32, object: u8, tat_s: f64, success: bool) -> TrialRecord {
        TrialRecord {
            subject: subject.to_string(),
            phase,
            block,
            trial: u32::from(object),
            object: ObjectId::new(object).unwrap(),
            scene: None,
            tat_s,
            takeover_s: None,
            grasp_at_takeover: None,
            expected_grasp: GraspType::Palmar,
            success,
            recording: None,
            t_start_s: 0.0,
            t_end_s: tat_s,
        }
    }

    #[test]
    fn medians_of_medians_and_exclusions() {
        let mut trials = Vec::new();
        for (i, s) in ["S1", "S2", "S3"].iter().enumerate() {
            for block in 1..=3 {
                // Per-subject block medians: 10 - block + i (objects 1 and 2 at +-1 around it).
                let m = 10.0 - block as f64 + i as f64;
                trials.push(trial(s, 1, block, 1, m - 1.0, true));
                trials.push(trial(s, 1, block, 2, m + 1.0, true));
                trials.push(trial(s, 1, block, 3, 99.0, false));
            }
        }
        trials.push(trial("S1", 1, 1, 4, f64::NAN, true));
        let a = analyse(&trials, &AnalysisParams::default());
        assert_eq!((a.trials_total, a.trials_used), (28, 18));
        let phase = &a.phases[0];
        assert_eq!(phase.blocks.len(), 3);
        assert_eq!((phase.blocks[0].median_s, phase.blocks[0].iqr_s), (10.0, 1.0));
        // Every subject improves every block: Friedman statistic n (k - 1) = 6.
        assert!((phase.friedman_blocks.statistic.unwrap() - 6.0).abs() < 1e-12);
        assert_eq!(phase.wilcoxon_blocks.len(), 3);
        let w = &phase.wilcoxon_blocks[0];
        assert_eq!((w.statistic, w.n_subjects), (Some(0.0), 3));
        // n = 3, all differences positive: exact p = 2/8, times 3 pairs.
        assert!((w.p.unwrap() - 0.25).abs() < 1e-15 && (w.p_bonferroni.unwrap() - 0.75).abs() < 1e-15);
        assert_eq!(phase.objects.iter().map(|o| o.object.number()).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!(phase.tukey_objects.len(), 1);
        assert!(a.notes.iter().any(|n| n.contains("9 unsuccessful")));
        assert!(a.notes.iter().any(|n| n.contains("non-finite")));
        assert_eq!(a.phase_comparison, vec![]);
    }

    #[test]
    fn degenerate_tables_do_not_panic() {
        let empty = analyse(&[], &AnalysisParams::default());
        assert!(empty.phases.is_empty());
        // One subject, one block, identical TATs in two phases.
        let trials = vec![trial("S1", 1, 1, 1, 5.0, true), trial("S1", 2, 1, 1, 5.0, true)];
        let a = analyse(&trials, &AnalysisParams::default());
        assert_eq!(a.phases.len(), 2);
        let phase = &a.phases[0];
        assert_eq!((phase.friedman_blocks.statistic, phase.friedman_blocks.p), (None, None));
        assert!(phase.wilcoxon_blocks.is_empty() && phase.tukey_objects.is_empty());
        assert_eq!((phase.shapiro_blocks[0].w, phase.blocks[0].iqr_s), (None, 0.0));
        assert_eq!(a.phase_comparison[0].statistic, Some(0.0));
        assert_eq!(a.phase_comparison[0].p, None);
        // A subject missing a block is left out of the Friedman test, with a note.
        let mut trials = Vec::new();
        for s in ["S1", "S2", "S3"] {
            for block in 1..=3 {
                if !(s == "S2" && block == 2) {
                    trials.push(trial(s, 1, block, 1, 10.0 - block as f64, true));
                }
            }
        }
        let a = analyse(&trials, &AnalysisParams::default());
        assert_eq!(a.phases[0].friedman_blocks.n_subjects, 2);
        assert!(a.phases[0].notes.iter().any(|n| n.contains("S2 (missing block 2)")), "{:?}", a.phases[0].notes);
    }
}
