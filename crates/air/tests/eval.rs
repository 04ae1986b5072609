//! `air eval` end to end on a few small arenas: generation, sharded runs that merge to the
//! unsharded results byte for byte (by `--shard i/n`, and by GNU parallel through
//! docs/eval/parallel.sh), a quiet progress display when piped, and the report.

use std::process::Command;
use std::sync::OnceLock;

use tests::{TempDir, run};

const AIR: &str = env!("CARGO_BIN_EXE_air");

/// Three one-gate arenas (short flights), generated once, and their unsharded results.
struct Batch {
    dir: TempDir,
    unsharded: String,
    stderr: String,
    /// The avoidance runs' trajectories, read as soon as they were flown: the shard tests
    /// fly the same arenas into the same run folders while other tests run.
    trajectories: Vec<Vec<String>>,
}

/// The trajectory of a run folder's telemetry (time, state, commands, truth) row by row.
fn trajectory(path: std::path::PathBuf) -> Vec<String> {
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let keep: Vec<usize> = header
        .iter()
        .enumerate()
        .filter(|(_, h)| *h == &"time_s" || *h == &"state" || h.starts_with("cmd_") || h.starts_with("truth_"))
        .map(|(i, _)| i)
        .collect();
    assert!(keep.len() >= 9, "{header:?}");
    lines.map(|l| keep.iter().map(|&i| l.split(',').nth(i).unwrap_or("")).collect::<Vec<_>>().join(",")).collect()
}

/// The arenas' avoidance trajectories under `runs`.
fn trajectories(runs: std::path::PathBuf) -> Vec<Vec<String>> {
    (7..10).map(|seed| trajectory(runs.join(format!("arena-{seed}-avoidance/telemetry.csv")))).collect()
}

fn sorted(text: &str) -> Vec<String> {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines.sort();
    lines
}

fn batch() -> &'static Batch {
    static B: OnceLock<Batch> = OnceLock::new();
    B.get_or_init(|| {
        let dir = TempDir::new("eval");
        std::fs::write(dir.join("spec.toml"), "gates = [1, 1]\n").expect("spec");
        let (code, out, err) = run(
            AIR,
            &[
                "eval",
                "gen",
                "--spec",
                &dir.arg("spec.toml"),
                "--count",
                "3",
                "--seed",
                "7",
                "--out",
                &dir.arg("cases"),
            ],
        );
        assert_eq!(code, 0, "{out}{err}");
        let (code, out, err) =
            run(AIR, &["eval", "run", &dir.arg("cases"), "--out", &dir.arg("all.jsonl"), "--runs", &dir.arg("runs")]);
        assert_eq!(code, 0, "{out}{err}");
        let unsharded = std::fs::read_to_string(dir.join("all.jsonl")).expect("results");
        let trajectories = trajectories(dir.join("runs"));
        Batch { dir, unsharded, stderr: err, trajectories }
    })
}

#[test]
fn gen_writes_one_folder_per_arena_with_its_three_files() {
    let b = batch();
    for seed in 7..10 {
        for f in ["arena.toml", "mission.toml", "case.toml"] {
            assert!(b.dir.join(&format!("cases/arena-{seed}/{f}")).exists(), "arena-{seed}/{f}");
        }
    }
}

#[test]
fn gen_writes_missions_that_check_config_accepts() {
    let b = batch();
    let (code, _, err) = run(AIR, &["check-config", &b.dir.arg("cases/arena-7/mission.toml")]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn run_writes_one_line_per_arena() {
    assert_eq!(batch().unsharded.lines().count(), 3, "{}", batch().unsharded);
}

#[test]
fn four_shards_merge_to_the_unsharded_results() {
    let b = batch();
    let dir = TempDir::new("eval-shards");
    let mut merged = String::new();
    for i in 0..4 {
        let out = dir.arg(&format!("shard-{i}.jsonl"));
        let shard = format!("{i}/4");
        let (code, o, e) = run(
            AIR,
            &["eval", "run", &b.dir.arg("cases"), "--shard", &shard, "--out", &out, "--runs", &b.dir.arg("runs")],
        );
        assert_eq!(code, 0, "{o}{e}");
        merged.push_str(&std::fs::read_to_string(&out).expect("shard results"));
    }
    assert_eq!(sorted(&merged), sorted(&b.unsharded));
}

#[test]
fn gnu_parallel_shards_merge_to_the_unsharded_results() {
    let b = batch();
    let out = TempDir::new("eval-parallel");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/eval/parallel.sh");
    let status = Command::new("bash")
        .args([script, &b.dir.arg("cases"), &out.path().display().to_string(), "2"])
        .env("AIR", AIR)
        .env("RUNS", b.dir.join("runs"))
        .output()
        .expect("bash");
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let merged = std::fs::read_to_string(out.join("results.jsonl")).expect("merged");
    assert_eq!(sorted(&merged), sorted(&b.unsharded));
}

#[test]
fn a_piped_run_shows_no_progress_bar() {
    assert!(!batch().stderr.contains('\r'), "{:?}", batch().stderr);
}

#[test]
fn a_rerun_skips_what_is_already_in_the_results() {
    let b = batch();
    let copy = TempDir::new("eval-resume");
    std::fs::write(copy.join("r.jsonl"), &b.unsharded).expect("copy");
    let (code, out, _) =
        run(AIR, &["eval", "run", &b.dir.arg("cases"), "--out", &copy.arg("r.jsonl"), "--runs", &copy.arg("runs")]);
    assert_eq!(code, 0);
    assert!(out.contains("flew 0"), "{out}");
}

#[test]
fn the_report_has_rates_with_intervals_and_plots() {
    let b = batch();
    let out = TempDir::new("eval-report");
    let (code, o, e) = run(AIR, &["eval", "report", &b.dir.arg("all.jsonl"), "--out", &out.arg("report")]);
    assert_eq!(code, 0, "{o}{e}");
    let md = std::fs::read_to_string(out.join("report/README.md")).expect("report");
    assert!(md.contains("95 % Wilson"), "{md}");
    assert!(out.join("report/success-by-bearing.svg").exists());
}

#[test]
fn a_bad_results_line_names_the_file_and_line() {
    let dir = TempDir::new("eval-bad");
    std::fs::write(dir.join("r.jsonl"), "{\"not\": 1}\n").expect("write");
    let (code, _, err) = run(AIR, &["eval", "report", &dir.arg("r.jsonl")]);
    assert_eq!(code, 1);
    assert!(err.contains("r.jsonl:1: not a results line"), "{err}");
}

/// Drawing only the frames a decision reads flies the same flights as drawing all of them:
/// the same results and the same trajectory, step by step.
#[test]
fn drawing_every_frame_flies_the_same_flights() {
    let b = batch();
    let dir = TempDir::new("eval-every-frame");
    let (code, o, e) = run(
        AIR,
        &[
            "eval",
            "run",
            &b.dir.arg("cases"),
            "--every-frame",
            "--out",
            &dir.arg("all.jsonl"),
            "--runs",
            &dir.arg("runs"),
        ],
    );
    assert_eq!(code, 0, "{o}{e}");
    let without_dirs = |text: &str| {
        let lines: Vec<String> = text
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).expect("json line");
                v["run_dir"] = serde_json::Value::Null;
                v.to_string()
            })
            .collect();
        sorted(&lines.join("\n"))
    };
    let every = std::fs::read_to_string(dir.join("all.jsonl")).expect("results");
    assert_eq!(without_dirs(&every), without_dirs(&b.unsharded));
    let every = trajectories(dir.join("runs"));
    for (seed, (every, lazy)) in (7..10).zip(every.iter().zip(&b.trajectories)) {
        assert_eq!(every, lazy, "arena-{seed}-avoidance/telemetry.csv");
    }
}

/// The fault matrix: every arena once per fault of the list, each line naming its fault,
/// and the report's fault section with rates by kind.
#[test]
fn a_fault_matrix_flies_each_fault_on_each_arena_and_reports_them() {
    let b = batch();
    let dir = TempDir::new("eval-faults");
    std::fs::write(dir.join("faults.toml"), "faults = [\"px4-heartbeat@2+5\", \"gust=0.5@2+2\"]\n").expect("list");
    let (code, o, e) = run(
        AIR,
        &[
            "eval",
            "run",
            &b.dir.arg("cases"),
            "--fault-matrix",
            &dir.arg("faults.toml"),
            "--out",
            &dir.arg("faults.jsonl"),
            "--runs",
            &dir.arg("runs"),
        ],
    );
    assert_eq!(code, 0, "{o}{e}");
    let text = std::fs::read_to_string(dir.join("faults.jsonl")).expect("results");
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).expect("json")).collect();
    assert_eq!(lines.len(), 6, "3 arenas x 2 faults: {text}");
    let heartbeat: Vec<&serde_json::Value> = lines.iter().filter(|l| l["fault"] == "px4-heartbeat@2+5").collect();
    assert_eq!(heartbeat.len(), 3);
    assert!(heartbeat.iter().all(|l| l["outcome"] == "failsafe"), "{text}");
    // Mixed with the fault-free results, the report keeps them apart.
    std::fs::write(dir.join("all.jsonl"), format!("{}{text}", b.unsharded)).expect("merge");
    let (code, md, e) = run(AIR, &["eval", "report", &dir.arg("all.jsonl")]);
    assert_eq!(code, 0, "{e}");
    assert!(md.contains("## Faults"), "{md}");
    assert!(md.contains("| `px4-heartbeat@2+5`, avoidance | 3 | 0 |"), "{md}");
    assert!(md.contains("| gust |"), "{md}");
    let (code, _, e) = run(
        AIR,
        &["eval", "run", &b.dir.arg("cases"), "--fault-matrix", &dir.arg("nope.toml"), "--out", &dir.arg("x.jsonl")],
    );
    assert_eq!(code, 1);
    assert!(e.contains("nope.toml"), "{e}");
}
