//! Regression tests of the fuzz targets: every kept input (`corpus/<target>/*`, what AFL++
//! found interesting, and `crashes/<target>/*`, the inputs that once crashed a target, each
//! fixed since) and every seed (`glo_fuzz::seeds`) runs through its harness; a panic fails the
//! test, naming the file.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use glo_fuzz::{harness, seeds, TARGETS};
use glo_ros::msg::MsgType;

fn inputs(dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .filter(|p| {
            // AFL's notes, not inputs.
            !p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with('.') || n == "README.txt" || n.ends_with(".md"))
        })
        .collect();
    v.sort();
    v
}

/// Runs `target` on each file of `sub/<target>/`; returns the failures and the count run.
fn replay(sub: &str, target: &str) -> (Vec<String>, usize) {
    let h = harness(target).expect("a target");
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(sub).join(target);
    let files = inputs(&dir);
    let mut failed = Vec::new();
    for f in &files {
        let data = std::fs::read(f).expect("an input file");
        if catch_unwind(AssertUnwindSafe(|| h(&data))).is_err() {
            failed.push(f.display().to_string());
        }
    }
    (failed, files.len())
}

fn check(sub: &str, need_some: bool) {
    let mut failed = Vec::new();
    for (target, _) in TARGETS {
        let (f, n) = replay(sub, target);
        eprintln!("{sub}/{target}: {n} inputs, {} failed", f.len());
        if need_some {
            assert!(n > 0, "{sub}/{target} holds no input");
        }
        failed.extend(f);
    }
    assert!(failed.is_empty(), "harnesses panicked on: {failed:#?}");
}

#[test]
fn the_corpus_replays_without_a_panic() {
    check("corpus", true);
}

#[test]
fn the_kept_crashes_replay_without_a_panic() {
    check("crashes", false);
}

#[test]
fn the_seeds_replay_without_a_panic() {
    let all = seeds::all();
    for (target, _) in TARGETS {
        assert!(
            all.iter().any(|s| s.target == *target),
            "no seed for {target}"
        );
    }
    for s in &all {
        let h = harness(s.target).expect("a target");
        if catch_unwind(AssertUnwindSafe(|| h(&s.bytes))).is_err() {
            panic!("{}/{}: the harness panicked on a seed", s.target, s.name);
        }
    }
}

/// Empty, one-byte and selector-only inputs of every target.
#[test]
fn trivial_inputs_replay_without_a_panic() {
    for (target, h) in TARGETS {
        for data in [&[][..], &[0], &[1], &[2], &[0xFF], &[0, 0, 0, 0]] {
            if catch_unwind(AssertUnwindSafe(|| h(data))).is_err() {
                panic!("{target}: the harness panicked on {data:?}");
            }
        }
    }
}

/// A message type added to the suite's list gets its seeds here (`seeds::cdr`).
#[test]
fn every_message_type_has_a_cdr_seed() {
    let cdr = seeds::cdr();
    for (i, t) in MsgType::ALL.iter().enumerate() {
        assert!(
            cdr.iter().any(|s| usize::from(s.bytes[0]) == i),
            "no CDR seed of {t} (add one to fuzz/src/seeds.rs)"
        );
    }
}
