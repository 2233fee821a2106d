//! Throughput of the session writer, printed, never asserted (run by hand, release build):
//!
//! ```text
//! cargo test --release -p dorsal-drivers --test recording_throughput -- --ignored --nocapture
//! ```
//!
//! The full stream of a session: 424 x 240 depth at 90 fps (synthetic frames with the D435's
//! noise, band and holes), hand state and EMG at 100 Hz, for 60 s of simulated time, written as
//! fast as the writer takes it (the producer waits while the queue is nearly full, so nothing
//! is dropped and the figure is the writer's speed). Reported: file size per minute of session,
//! real-time factor, and the writer thread's CPU time per second of session (from
//! `/proc/self/task/*/stat`, Linux).

mod recording_support;

use std::time::Instant;

use dorsal_core::rng::SeededRng;
use dorsal_core::time::Timestamp;
use dorsal_drivers::recording::{DepthFilter, SessionInfo, SessionReader, SessionWriter, WriterParams};
use recording_support::*;

/// Clock ticks per second of `/proc` CPU times (USER_HZ; 100 on Linux x86-64 and arm64).
const USER_HZ: f64 = 100.0;

/// CPU seconds (user + system) of this process's thread named `name`, if `/proc` has it.
fn thread_cpu_secs(name: &str) -> Option<f64> {
    for entry in std::fs::read_dir("/proc/self/task").ok()? {
        let dir = entry.ok()?.path();
        let comm = std::fs::read_to_string(dir.join("comm")).ok()?;
        if comm.trim() == name {
            let stat = std::fs::read_to_string(dir.join("stat")).ok()?;
            let after = stat.rsplit_once(')')?.1;
            let f: Vec<&str> = after.split_whitespace().collect();
            // Fields 14 and 15 of stat (utime, stime) are 11 and 12 after the ')'.
            let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
            return Some(ticks / USER_HZ);
        }
    }
    None
}

struct Figures {
    sim_secs: f64,
    wall_secs: f64,
    file_bytes: u64,
    input_bytes: u64,
    writer_cpu_secs: Option<f64>,
    messages: u64,
    read_secs: f64,
}

fn run(
    name: &str,
    sim_secs: f64,
    params: WriterParams,
    frames: &[dorsal_core::depth::DepthFrame],
) -> Figures {
    let path = temp_path(name);
    let w = SessionWriter::create_with(
        &path,
        SessionInfo { session: name.into(), ..SessionInfo::default() },
        params,
    )
    .expect("create");
    let n_depth = (sim_secs * 90.0) as u64;
    let n_hand = (sim_secs * 100.0) as u64;
    let cap = w.stats().queue_capacity;
    let (mut d, mut h) = (0u64, 0u64);
    let mut input_bytes = 0u64;
    let start = Instant::now();
    while d < n_depth || h < n_hand {
        while w.stats().queue_depth + 2 >= cap {
            std::thread::yield_now();
        }
        let (td, th) = (d * DEPTH_PERIOD_NS, h * HAND_PERIOD_NS);
        if d < n_depth && td <= th {
            let mut f = frames[(d % frames.len() as u64) as usize].clone();
            f.timestamp = Timestamp::from_ns(td);
            f.frame_index = d;
            input_bytes += 2 * f.z16.len() as u64;
            w.log_depth(f);
            d += 1;
        } else {
            w.log_hand_state(&hand_state(h));
            w.log_emg(&emg(h));
            h += 1;
        }
    }
    // Read the writer thread's CPU time before it exits.
    w.flush().expect("flush");
    let writer_cpu_secs = thread_cpu_secs("dorsal-recorder");
    let stats = w.finish().expect("finish");
    let wall_secs = start.elapsed().as_secs_f64();
    assert_eq!(stats.dropped_full, 0);
    let read_start = Instant::now();
    let r = SessionReader::open(&path).expect("open");
    let frames_read = r.iter_depth_frames().filter(Result::is_ok).count() as u64;
    let read_secs = read_start.elapsed().as_secs_f64();
    assert_eq!(frames_read, n_depth);
    let messages = r.message_counts().values().sum();
    let file_bytes = std::fs::metadata(&path).expect("meta").len();
    let _ = std::fs::remove_file(&path);
    Figures { sim_secs, wall_secs, file_bytes, input_bytes, writer_cpu_secs, messages, read_secs }
}

fn frames() -> Vec<dorsal_core::depth::DepthFrame> {
    let mut rng = SeededRng::new(2024);
    (0..90u64).map(|i| synthetic_depth(&mut rng, i, Timestamp::ZERO)).collect()
}

fn print(label: &str, f: &Figures) {
    let mb_per_min = f.file_bytes as f64 / 1e6 / f.sim_secs * 60.0;
    let cpu = f.writer_cpu_secs.map_or("n/a".to_string(), |c| format!("{:.3}", c / f.sim_secs));
    println!(
        "{label:<34} {mb_per_min:>8.1} MB/min  ratio {:>5.2}  x{:>6.1} real time  {:>6.1} MB/s in  writer CPU {cpu} s/s  {} msgs",
        f.input_bytes as f64 / f.file_bytes as f64,
        f.sim_secs / f.wall_secs,
        f.input_bytes as f64 / 1e6 / f.wall_secs,
        f.messages,
    );
}

#[test]
#[ignore = "throughput figures, run by hand in release"]
fn throughput_of_a_full_session() {
    let frames = frames();
    let f = run("throughput-60s", 60.0, WriterParams::default(), &frames);
    println!("60 s of 90 fps 424x240 depth + 100 Hz hand + 100 Hz EMG, default parameters:");
    print("default", &f);
    println!(
        "  {:.1} MB file, {:.2} s wall; 10 minutes would be {:.0} MB; all depth frames read back in {:.2} s (x{:.1} real time)",
        f.file_bytes as f64 / 1e6,
        f.wall_secs,
        f.file_bytes as f64 / 1e6 * 10.0,
        f.read_secs,
        f.sim_secs / f.read_secs
    );
}

#[test]
#[ignore = "throughput figures, run by hand in release"]
fn throughput_of_the_parameter_choices() {
    let frames = frames();
    let base = WriterParams::default();
    let secs = 10.0;
    let variants: Vec<(&str, WriterParams)> = vec![
        ("default (zstd 1, 4 MiB, img 10 Hz)", base.clone()),
        ("zstd level 3", WriterParams { zstd_level: 3, ..base.clone() }),
        ("zstd level 6", WriterParams { zstd_level: 6, ..base.clone() }),
        ("zstd 2 worker threads", WriterParams { zstd_threads: 2, ..base.clone() }),
        ("chunks 1 MiB", WriterParams { chunk_target_bytes: 1 << 20, ..base.clone() }),
        ("chunks 16 MiB", WriterParams { chunk_target_bytes: 16 << 20, ..base.clone() }),
        ("raw z16 layout (no delta filter)", WriterParams { depth_filter: DepthFilter::Raw, ..base.clone() }),
        (
            "raw z16, zstd level 3",
            WriterParams { depth_filter: DepthFilter::Raw, zstd_level: 3, ..base.clone() },
        ),
        ("no Foxglove images", WriterParams { foxglove_image_interval_ns: None, ..base.clone() }),
        ("Foxglove image every frame", WriterParams { foxglove_image_interval_ns: Some(0), ..base.clone() }),
    ];
    println!("{secs} s of 90 fps 424x240 depth + 100 Hz hand + 100 Hz EMG:");
    for (label, p) in variants {
        let f = run(&format!("variant-{}", label.replace(' ', "-")), secs, p, &frames);
        print(label, &f);
    }
}
