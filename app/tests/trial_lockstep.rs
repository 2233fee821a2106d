//! Every Table 1 target of every scene (Phase I 01-10, Phase II A-D places 1-4: 26 trials) run
//! in-process in lockstep through the library: each must succeed (held with the Table 1 grasp
//! type, carried to area B, released) with the Table 1 grasp type prepared at the takeover.
//! The trials run in parallel; each is deterministic for its seed.

use dorsal_app::runtime::trial::{TrialParams, TrialReport, TrialSpec, run_lockstep_trial};
use dorsal_drivers::sim::{build_scene, scene_ids};
use rayon::prelude::*;

fn specs() -> Vec<TrialSpec> {
    scene_ids()
        .into_iter()
        .flat_map(|id| {
            let scene = build_scene(id).expect("library scene");
            scene
                .targets
                .iter()
                .map(|t| TrialSpec { scene: id, place: t.place, seed: 0, params: TrialParams::default() })
                .collect::<Vec<_>>()
        })
        .collect()
}

fn row(r: &TrialReport) -> String {
    let t = r.at_takeover.as_ref();
    format!(
        "{:<10} {} {:<20} takeover {:<8} {:>6.1} mm {:>6.1} deg | Table 1 {:<8} {:>3} mm | TAT {:>5} s | wall {:>5.2} s | {}",
        r.scene,
        r.place,
        r.target,
        t.map_or("-".into(), |t| t.grasp_type.to_string()),
        t.map_or(f32::NAN, |t| t.size_mm),
        t.map_or(f32::NAN, |t| t.wrist_deg),
        r.expected.grasp_type,
        r.expected.grasp_dim_mm,
        r.tat_s.map_or("-".into(), |v| format!("{v:.2}")),
        r.wall_secs,
        r.failure.as_deref().unwrap_or("ok")
    )
}

#[test]
fn every_table1_target_is_grasped_with_its_table1_grasp_type() {
    let specs = specs();
    assert_eq!(specs.len(), 26, "10 Phase I objects and 4 x 4 Phase II places");
    let reports: Vec<TrialReport> =
        specs.par_iter().map(|s| run_lockstep_trial(s).expect("the trial runs")).collect();
    let mut failures = Vec::new();
    for r in &reports {
        println!("{}", row(r));
        let takeover = r.at_takeover.as_ref().map(|t| t.grasp_type);
        if !r.success
            || takeover != Some(r.expected.grasp_type)
            || r.held_grasp_type != Some(r.expected.grasp_type)
        {
            failures.push(row(r));
        }
        if let Some(tat) = r.tat_s {
            // The TAT spans the approach, the pre-shape, the grasp and the carry.
            assert!((3.0..30.0).contains(&tat), "{}", row(r));
        }
    }
    assert!(failures.is_empty(), "failed trials:\n{}", failures.join("\n"));
}
