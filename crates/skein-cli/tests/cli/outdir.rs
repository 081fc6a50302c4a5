//! Output folders (`skein_cli::outdir`): skein never replaces what it did
//! not write. A folder that appears during a run is kept, two runs into one
//! folder both report honestly, `--force` replaces only skein's folders,
//! killed runs' staging folders are cleaned, I/O errors have their own exit
//! status, default runs never collide. Also the command line's conveniences
//! (`--threads` bounds, bare `skein`, `validate --preset --seed`) and the
//! summary's verdict.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use crate::command::{interrupt, skein, text};
use crate::faults::fig4;

/// paper-fig4 for 10⁶ s: runs until it is stopped.
fn endless() -> String {
    fig4(&[("t_end = 50.0", "t_end = 1e6"), ("output_dt = 0.01", "output_dt = 1.0")])
}

/// paper-fig4 for 1 s: a quick run.
fn quick() -> String {
    fig4(&[("t_end = 50.0", "t_end = 1.0"), ("output_dt = 0.01", "output_dt = 0.1")])
}

fn spawn(args: &[&str], dir: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_skein"))
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits until `child` writes its trajectory into `.BASE.skein-staging-PID` in `dir`.
fn wait_staging(child: &Child, dir: &Path, base: &str) -> PathBuf {
    let staging = dir.join(format!(".{base}.skein-staging-{}", child.id()));
    let start = Instant::now();
    while !staging.join("trajectory.csv").exists() {
        assert!(start.elapsed() < Duration::from_secs(30), "the run never started writing");
        std::thread::sleep(Duration::from_millis(20));
    }
    staging
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn names(dir: &Path) -> Vec<String> {
    let mut n: Vec<String> =
        fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    n.sort();
    n
}

/// The folder the `output:` line of a run's stdout names.
fn output_line(o: &Output) -> String {
    let stdout = String::from_utf8_lossy(&o.stdout);
    let line = stdout.lines().find_map(|l| l.trim().strip_prefix("output: ")).unwrap_or_else(|| panic!("{stdout}"));
    line.to_string()
}

#[test]
fn a_folder_that_appears_during_a_run_is_kept_and_the_result_goes_beside_it() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("long.toml"), endless()).unwrap();
    let child = spawn(&["run", "long.toml", "--out", "res"], tmp.path());
    wait_staging(&child, tmp.path(), "res");
    fs::create_dir(tmp.path().join("res")).unwrap();
    fs::write(tmp.path().join("res/notes.txt"), "mine").unwrap();
    let o = interrupt(child);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert_eq!(names(&tmp.path().join("res")), ["notes.txt"]);
    assert_eq!(fs::read_to_string(tmp.path().join("res/notes.txt")).unwrap(), "mine");
    let kept = output_line(&o);
    assert!(kept.starts_with("res-") && kept != "res", "{kept}");
    assert!(text(&o).contains(&format!("this run's result is in {kept}")), "{}", text(&o));
    assert!(text(&o).contains("a folder skein did not write"), "{}", text(&o));
    assert_eq!(summary(&tmp.path().join(&kept))["status"], "interrupted");
    assert_eq!(names(tmp.path()), ["long.toml", "res", kept.as_str()]);
}

#[test]
fn two_runs_into_one_folder_both_report_honestly_and_both_results_are_kept() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("long.toml"), endless()).unwrap();
    let first = spawn(&["run", "long.toml", "--seed", "1", "--out", "same"], tmp.path());
    let second = spawn(&["run", "long.toml", "--seed", "2", "--out", "same"], tmp.path());
    wait_staging(&first, tmp.path(), "same");
    wait_staging(&second, tmp.path(), "same");
    let (first, second) = (interrupt(first), interrupt(second));
    assert_eq!(first.status.code(), Some(1), "interrupted, published: {}", text(&first));
    assert_eq!(output_line(&first), "same");
    assert_eq!(summary(&tmp.path().join("same"))["seed"], 1);
    assert_eq!(second.status.code(), Some(3), "{}", text(&second));
    let kept = output_line(&second);
    assert_ne!(kept, "same");
    assert!(text(&second).contains("the output of another skein process"), "{}", text(&second));
    assert_eq!(summary(&tmp.path().join(&kept))["seed"], 2);
}

#[test]
fn force_replaces_only_a_folder_skein_wrote() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    fs::write(dir.join("q.toml"), quick()).unwrap();
    let o = skein(&["run", "q.toml", "--out", "skein-run"], dir);
    assert!(o.status.success(), "{}", text(&o));
    fs::write(dir.join("victim.txt"), "precious").unwrap();
    fs::create_dir(dir.join("data")).unwrap();
    fs::write(dir.join("data/x.csv"), "1,2").unwrap();
    std::os::unix::fs::symlink("skein-run", dir.join("link")).unwrap();
    fs::create_dir(dir.join("annotated")).unwrap();
    for f in fs::read_dir(dir.join("skein-run")).unwrap() {
        let f = f.unwrap();
        fs::copy(f.path(), dir.join("annotated").join(f.file_name())).unwrap();
    }
    fs::write(dir.join("annotated/notes.txt"), "mine").unwrap();
    let before = names(dir);
    let run_files = names(&dir.join("skein-run"));
    for (out, says) in [
        ("victim.txt", "is a file, not a folder skein wrote"),
        ("data", "has no .skein-output.json"),
        ("link", "is a symbolic link"),
        ("annotated", "holds notes.txt that skein did not write"),
    ] {
        let o = skein(&["run", "q.toml", "--out", out, "--force"], dir);
        assert_eq!(o.status.code(), Some(2), "{out}: {}", text(&o));
        assert!(text(&o).contains(says), "{out}: {}", text(&o));
        assert!(text(&o).contains("nothing was touched"), "{out}: {}", text(&o));
        assert_eq!(names(dir), before, "{out}");
    }
    assert_eq!(fs::read_to_string(dir.join("victim.txt")).unwrap(), "precious");
    assert_eq!(names(&dir.join("data")), ["x.csv"]);
    assert_eq!(fs::read_link(dir.join("link")).unwrap(), Path::new("skein-run"));
    assert_eq!(names(&dir.join("skein-run")), run_files);
    assert_eq!(fs::read_to_string(dir.join("annotated/notes.txt")).unwrap(), "mine");
    // A skein folder (with its plots) is replaced, and nothing is left beside it.
    let o = skein(&["plot", "skein-run"], dir);
    assert!(o.status.success(), "{}", text(&o));
    let o = skein(&["run", "q.toml", "--seed", "9", "--out", "skein-run", "--force"], dir);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(summary(&dir.join("skein-run"))["seed"], 9);
    assert_eq!(names(dir), before);
    let marker: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.join("skein-run/.skein-output.json")).unwrap()).unwrap();
    assert_eq!((marker["tool"].as_str(), marker["kind"].as_str()), (Some("skein"), Some("run")));
    assert_eq!(marker["scenario_sha256"], summary(&dir.join("skein-run"))["scenario_sha256"]);
}

#[test]
fn a_killed_runs_staging_folder_is_reported_and_cleaned() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    fs::write(dir.join("long.toml"), endless()).unwrap();
    fs::write(dir.join("q.toml"), quick()).unwrap();
    let kill = |out: &str| {
        let mut child = spawn(&["run", "long.toml", "--out", out], dir);
        let staging = wait_staging(&child, dir, out);
        child.kill().unwrap();
        child.wait().unwrap();
        assert!(staging.join("trajectory.csv").exists());
        staging
    };
    // The next run into the same place cleans it.
    let staging = kill("res");
    let o = skein(&["run", "q.toml", "--out", "res"], dir);
    assert!(o.status.success(), "{}", text(&o));
    let name = staging.file_name().unwrap().to_string_lossy().into_owned();
    assert!(text(&o).contains(&format!("removed {name}: the staging folder")), "{}", text(&o));
    assert!(!staging.exists());
    // `skein clean` cleans any; a look-alike without a marker is left alone.
    let staging = kill("other");
    fs::create_dir(dir.join(".mine.skein-staging-999999")).unwrap();
    let o = skein(&["clean"], dir);
    assert!(o.status.success(), "{}", text(&o));
    assert!(!staging.exists(), "{}", text(&o));
    assert!(text(&o).contains("removed ./.other.skein-staging-"), "{}", text(&o));
    assert!(text(&o).contains("./.mine.skein-staging-999999 looks like a staging folder"), "{}", text(&o));
    assert!(dir.join(".mine.skein-staging-999999").exists());
    assert_eq!(names(dir), [".mine.skein-staging-999999", "long.toml", "q.toml", "res"]);
}

/// A tmpfs mounted at a folder for the test's life (root only).
struct Mount(PathBuf);

impl Mount {
    fn tmpfs(at: &Path, options: &str) -> Option<Self> {
        fs::create_dir_all(at).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs"])
            .arg(at)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Self(at.to_path_buf()))
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn io_errors_exit_with_status_3() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    fs::write(dir.join("q.toml"), quick()).unwrap();
    // /proc takes no folders, even from root.
    let o = skein(&["run", "q.toml", "--out", "/proc/skein-test/res"], dir);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(text(&o).contains("/proc/skein-test"), "{}", text(&o));
    // A disk that fills up during the run: the staging folder is removed.
    match Mount::tmpfs(&dir.join("tiny"), "size=64k") {
        Some(_mount) => {
            let o = skein(&["run", "--out", "tiny/res"], dir);
            assert_eq!(o.status.code(), Some(3), "{}", text(&o));
            assert!(text(&o).contains("No space left on device"), "{}", text(&o));
            assert!(names(&dir.join("tiny")).is_empty(), "{:?}", names(&dir.join("tiny")));
        }
        None => eprintln!("skipped the disk-full case: mounting a tmpfs needs root"),
    }
    // A read-only file system.
    match Mount::tmpfs(&dir.join("ro"), "ro,size=64k") {
        Some(_mount) => {
            let o = skein(&["run", "q.toml", "--out", "ro/res"], dir);
            assert_eq!(o.status.code(), Some(3), "{}", text(&o));
            assert!(text(&o).contains("Read-only file system"), "{}", text(&o));
        }
        None => eprintln!("skipped the read-only case: mounting a tmpfs needs root"),
    }
}

#[test]
fn default_runs_each_get_a_folder_and_latest_links_the_newest() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    fs::write(dir.join("q.toml"), quick()).unwrap();
    let mut outputs = Vec::new();
    for seed in ["1", "2"] {
        let o = skein(&["run", "q.toml", "--seed", seed, "--quiet"], dir);
        assert!(o.status.success(), "{}", text(&o));
        outputs.push(output_line(&o));
    }
    assert_ne!(outputs[0], outputs[1]);
    let root = dir.join("out/paper-fig4");
    let mut want: Vec<String> =
        outputs.iter().map(|o| o.strip_prefix("out/paper-fig4/").unwrap().to_string()).collect();
    want.push("latest".into());
    want.sort();
    assert_eq!(names(&root), want);
    assert_eq!(summary(&dir.join(&outputs[0]))["seed"], 1);
    assert_eq!(summary(&root.join("latest"))["seed"], 2);
    // `skein view out/paper-fig4` reads the newest.
    let o = skein(&["view", "out/paper-fig4"], dir);
    assert!(o.status.success(), "{}", text(&o));
    assert!(dir.join(&outputs[1]).join("view.html").exists(), "{}", text(&o));
}

#[test]
fn threads_is_bounded_and_only_on_the_commands_that_use_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    for args in [&["--threads", "10000", "validate", "--preset", "paper-fig4"][..], &["run", "--threads", "1000000"]] {
        let start = Instant::now();
        let o = skein(args, dir);
        assert!(start.elapsed() < Duration::from_secs(10), "{args:?}");
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(text(&o).contains("expected 1 to 1024 worker threads"), "{}", text(&o));
    }
    let o = skein(&["--threads", "1024", "validate", "--preset", "paper-fig4"], dir);
    assert!(o.status.success(), "{}", text(&o));
    for (cmd, has) in [("run", true), ("sweep", true), ("bench", true), ("preset", false), ("validate", false)] {
        let o = skein(&[cmd, "--help"], dir);
        assert_eq!(String::from_utf8_lossy(&o.stdout).contains("--threads"), has, "{cmd}");
    }
    let o = skein(&["--threads", "1", "bench", "--max-n", "100", "--agent-steps", "2000", "--json", "b.json"], dir);
    assert!(o.status.success(), "{}", text(&o));
    let rows: Vec<serde_json::Value> = serde_json::from_str(&fs::read_to_string(dir.join("b.json")).unwrap()).unwrap();
    assert_eq!(rows.iter().map(|r| r["threads"].as_u64().unwrap()).collect::<Vec<_>>(), [1]);
}

/// `run --threads N` sizes the pool before the scenario is built: building
/// a swarm of 512 agents or more runs on the pool (validation included),
/// which would otherwise start it on every core, and a started pool keeps
/// its size.
#[test]
fn run_threads_holds_for_a_swarm_built_in_parallel() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let o = skein(&["preset", "swarm-10k"], dir);
    assert!(o.status.success(), "{}", text(&o));
    let toml = String::from_utf8(o.stdout).unwrap();
    let (long, short) = ("\nt_end = 10.0\noutput_dt = 1.0\n", "\nt_end = 0.02\noutput_dt = 0.01\n");
    assert!(toml.contains(long), "{toml}");
    fs::write(dir.join("s.toml"), toml.replace(long, short)).unwrap();
    for (threads, said) in [("1", "s on 1 thread\n"), ("2", "s on 2 threads\n")] {
        let out = format!("o{threads}");
        let o = skein(&["run", "--threads", threads, "s.toml", "--out", &out], dir);
        assert!(o.status.success(), "{}", text(&o));
        assert!(String::from_utf8_lossy(&o.stdout).contains(said), "--threads {threads}: {}", text(&o));
    }
}

#[test]
fn bare_skein_prints_help_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&[], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    let t = text(&o);
    assert!(t.contains("Usage: skein") && t.contains("Exit status:"), "{t}");
    assert!(names(tmp.path()).is_empty());
}

#[test]
fn validate_takes_a_preset_and_a_seed() {
    let tmp = tempfile::tempdir().unwrap();
    let o = skein(&["validate", "--preset", "paper-fig4", "--seed", "7"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("preset paper-fig4: valid (4 agents, dim 2)"), "{}", text(&o));
    let o = skein(&["validate", "--preset", "nope"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("skein presets"), "{}", text(&o));
    let o = skein(&["validate"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_run_whose_agents_all_fail_is_not_converged() {
    let tmp = tempfile::tempdir().unwrap();
    let body = quick() + "\n[[events]]\nt = 0.5\nfail = [1, 2, 3, 4]\n";
    fs::write(tmp.path().join("f.toml"), body).unwrap();
    let o = skein(&["run", "f.toml", "--out", "o"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&tmp.path().join("o"));
    assert_eq!((s["status"].as_str(), s["agents_alive"].as_u64()), (Some("ok"), Some(0)));
    assert_eq!(s["converged"], false);
    assert!(text(&o).contains("not converged: every agent failed (the last at t = 0.5)"), "{}", text(&o));
}

#[test]
fn the_verdict_says_what_it_measured() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("q.toml"), quick()).unwrap();
    // 1 s is too short for consensus: the reason is given in words.
    let o = skein(&["run", "q.toml", "--out", "o"], tmp.path());
    assert!(o.status.success(), "{}", text(&o));
    let s = summary(&tmp.path().join("o"));
    assert_eq!(s["converged"], false);
    let t = text(&o);
    assert!(t.contains("not converged: the final max velocity error") && t.contains("is above 1e-2"), "{t}");
    // A leader speed of 1e300: the state leaves the representable range.
    let huge = quick().replacen("velocity = [", "velocity = [1e300, 0.0] # ", 1);
    fs::write(tmp.path().join("h.toml"), huge).unwrap();
    let o = skein(&["run", "h.toml", "--out", "h"], tmp.path());
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let reason = summary(&tmp.path().join("h"))["reason"].as_str().unwrap().to_string();
    assert!(reason.contains("the state left the range a 64-bit float can represent"), "{reason}");
    assert!(!reason.contains("fell below its floor"), "{reason}");
}
