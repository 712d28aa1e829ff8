//! Nothing lost, nothing stale, no panic: output folders belong to one run, a closed
//! stdout ends a binary quietly, and a batch resumes without redoing finished images.

mod common;

use common::{reconstruct_image, root, simulate};
use std::process::{Command, Stdio};

fn names(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_run_owns_its_folder_and_leaves_nothing_stale() {
    let dir = tempfile::tempdir().unwrap();
    let sc = root().join("calib-data/scenes/paper-trig-1deg.json");
    let sim = dir.path().join("sim");
    simulate(sc.to_str().unwrap(), &sim, &["--format", "png16"]);
    simulate(sc.to_str().unwrap(), &sim, &["--format", "tiff16"]);
    let n = names(&sim);
    assert!(
        n.contains(&"image.tiff".into()) && !n.contains(&"image.png".into()),
        "{n:?}"
    );
    assert!(!n.iter().any(|f| f.starts_with(".tmp-")), "{n:?}");
    // A full run, then an inclination-only run in the same folder: no height file stays.
    let img = root().join("calib-data/samples/inspection-mix.png");
    let out = dir.path().join("out");
    assert!(reconstruct_image(&img, &out, &[]).status.success());
    assert!(out.join("height.tiff").exists());
    assert!(
        reconstruct_image(&img, &out, &["--inclination-only"])
            .status
            .success()
    );
    let n = names(&out);
    assert!(
        !n.iter()
            .any(|f| f.starts_with("height") || f.starts_with("surface")),
        "{n:?}"
    );
    assert!(n.contains(&"inclination.tiff".into()) && n.contains(&"summary.json".into()));
    // Somebody else's folder is refused (exit 2, one line), unless --force.
    let foreign = dir.path().join("foreign");
    std::fs::create_dir(&foreign).unwrap();
    std::fs::write(foreign.join("notes.txt"), "mine").unwrap();
    let o = reconstruct_image(&img, &foreign, &[]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("--force") && e.trim().lines().count() == 1,
        "{e}"
    );
    assert!(
        reconstruct_image(&img, &foreign, &["--force"])
            .status
            .success()
    );
    assert!(foreign.join("notes.txt").exists() && foreign.join("summary.json").exists());
}

#[test]
fn a_closed_stdout_is_no_panic() {
    let fit = root().join("calib-data/calibration/fit.json");
    let img = root().join("calib-data/samples/convex-37um.png");
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_reconstruct"))
        .args([
            "--calib",
            fit.to_str().unwrap(),
            img.to_str().unwrap(),
            "-o",
        ])
        .arg(dir.path().join("o"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!e.contains("panicked"), "{e}");
    assert_ne!(o.status.code(), Some(101), "{e}");
    // The outputs were written whole before anything was printed.
    assert!(dir.path().join("o/summary.json").exists());
}

#[test]
fn a_batch_resumes_and_a_new_batch_replaces_the_old_one() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    std::fs::create_dir(&input).unwrap();
    for s in ["convex-37um.png", "inspection-mix.png"] {
        std::fs::copy(root().join("calib-data/samples").join(s), input.join(s)).unwrap();
    }
    let out = dir.path().join("out");
    assert!(
        reconstruct_image(&input, &out, &["--no-mesh"])
            .status
            .success()
    );
    let first = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let stamp = std::fs::metadata(out.join("00000-convex-37um/summary.json"))
        .unwrap()
        .modified()
        .unwrap();
    // --resume takes both from the first run: same summary, folders untouched.
    let o = reconstruct_image(&input, &out, &["--no-mesh", "--resume", "--json"]);
    assert!(o.status.success());
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        j["images"]
            .as_array()
            .unwrap()
            .iter()
            .all(|i| i["resumed"] == true)
    );
    assert_eq!(
        std::fs::read_to_string(out.join("summary.csv")).unwrap(),
        first
    );
    let again = std::fs::metadata(out.join("00000-convex-37um/summary.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(stamp, again);
    // A batch of only the second image into the same folder: the first one's folder goes.
    std::fs::remove_file(input.join("convex-37um.png")).unwrap();
    assert!(
        reconstruct_image(&input, &out, &["--no-mesh"])
            .status
            .success()
    );
    let n = names(&out);
    assert!(n.contains(&"00000-inspection-mix".into()), "{n:?}");
    assert!(!n.iter().any(|f| f.contains("convex")), "{n:?}");
}
