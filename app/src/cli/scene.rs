//! `dorsal scene list`: every simulated scene, its object parts and their ground truth.

use anyhow::Result;
use clap::{Args, Subcommand};
use dorsal_drivers::sim::describe_scenes;

/// `dorsal scene ...`
#[derive(Debug, Args)]
pub struct SceneArgs {
    #[command(subcommand)]
    pub command: SceneCommand,
}

/// Scene subcommands.
#[derive(Debug, Subcommand)]
pub enum SceneCommand {
    /// Print every scene and object part (with ground truth for targets).
    List {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

/// Runs the command.
pub fn run(args: &SceneArgs) -> Result<()> {
    match args.command {
        SceneCommand::List { json } => {
            let scenes = describe_scenes()?;
            if json {
                outln!("{}", serde_json::to_string_pretty(&scenes)?);
                return Ok(());
            }
            for s in &scenes {
                outln!("{}", s.id);
                for p in &s.parts {
                    let c = p.center_m;
                    let mut line = format!(
                        "  part {:>2}  {:<34} {:<13} at ({:>6.1}, {:>6.1}, {:>6.1}) mm{}",
                        p.index,
                        p.name,
                        p.shape,
                        c[0] * 1e3,
                        c[1] * 1e3,
                        c[2] * 1e3,
                        if p.transparent { "  transparent" } else { "" }
                    );
                    if let Some(gt) = &p.ground_truth {
                        line += &format!(
                            "  -> {} {} {} mm, {} grasp",
                            gt.kind, gt.approach, gt.grasp_dim_mm, gt.grasp
                        );
                    }
                    outln!("{line}");
                }
                for t in &s.targets {
                    outln!(
                        "  target place {}: part {} ({:02} {}), approach {}",
                        t.place, t.part, t.object_id, t.tag, t.approach
                    );
                }
            }
            Ok(())
        }
    }
}
