//! Crash-safe saves: a child process saves a profile and a session in a loop, alternating two
//! versions, and is killed with SIGKILL at random moments, hundreds of times; after each kill the
//! profile and the session on disk must be one complete version or the other.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    missing_docs
)]

use std::path::Path;
use std::time::Duration;

use deskrange::session::{self, Session};
use deskrange::solver::Profile;

fn versions() -> ([Profile; 2], [Session; 2]) {
    let (a, _) = Profile::load_str(include_str!("../../assets/demo/profile.toml")).unwrap();
    let mut b = a.clone();
    b.name = Some("version-b".to_owned());
    if let Some(ws) = b.workspace.as_mut() {
        ws.camera_height_m = 0.61;
    }
    let frames = deskrange::formats::read_frames(
        include_str!("../../assets/demo/detections.jsonl").as_bytes(),
    )
    .unwrap();
    let session = |p: &Profile, n: usize| Session {
        name: "run".to_owned(),
        profile: p.clone(),
        frames: (0..n).map(|i| format!("demo:{i}")).collect(),
        // Many lines, so a kill lands inside a write often.
        detections: frames.iter().cycle().take(n).cloned().collect(),
        results: Vec::new(),
        measured: Vec::new(),
    };
    let sa = session(&a, 400);
    let sb = session(&b, 250);
    ([a, b], [sa, sb])
}

/// Saves the two versions in turn: forever in the child process the crash test starts (and kills)
/// with `DESKRANGE_CRASH_DIR` set; run on its own, 20 saves into a temporary folder whose last
/// version must read back whole.
#[test]
fn child_save_loop() {
    let (profiles, sessions) = versions();
    let save = |dir: &Path, i: usize| {
        let k = i % 2;
        session::save_profile(&dir.join("profile.toml"), &profiles[k]).unwrap();
        session::save_session(&dir.join("sessions"), &sessions[k]).unwrap();
    };
    let Some(dir) = std::env::var_os("DESKRANGE_CRASH_DIR") else {
        let dir = tempfile::tempdir().unwrap();
        for i in 0..20 {
            save(dir.path(), i);
        }
        let text = std::fs::read_to_string(dir.path().join("profile.toml")).unwrap();
        assert_eq!(Profile::load_str(&text).unwrap().0, profiles[1]);
        let s = session::load_session(&dir.path().join("sessions/run")).unwrap();
        assert_eq!(s.detections, sessions[1].detections);
        return;
    };
    let dir = Path::new(&dir);
    for i in 0usize.. {
        save(dir, i);
        if i == 1 {
            std::fs::write(dir.join("ready"), b"").unwrap();
        }
    }
}

#[test]
fn sigkill_during_saves_leaves_the_old_or_the_new_version() {
    let dir = tempfile::tempdir().unwrap();
    let (profiles, sessions) = versions();
    let mut seed = 12345u64;
    let mut next = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        seed >> 33
    };
    let rounds = 200;
    for round in 0..rounds {
        let _ = std::fs::remove_file(dir.path().join("ready"));
        let mut child = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "crash_safe::child_save_loop",
                "--test-threads",
                "1",
            ])
            .env("DESKRANGE_CRASH_DIR", dir.path())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // Until both files exist once, then a random moment within the next ~40 ms.
        let t0 = std::time::Instant::now();
        while !dir.path().join("ready").exists() {
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "the child never got going"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        std::thread::sleep(Duration::from_micros(next() % 40_000));
        child.kill().unwrap(); // SIGKILL on Unix
        child.wait().unwrap();

        let text = std::fs::read_to_string(dir.path().join("profile.toml")).unwrap();
        let (p, _) = Profile::load_str(&text)
            .unwrap_or_else(|e| panic!("round {round}: the profile is broken: {e}"));
        assert!(
            p == profiles[0] || p == profiles[1],
            "round {round}: a profile that is neither version"
        );
        let s = session::load_session(&dir.path().join("sessions/run"))
            .unwrap_or_else(|e| panic!("round {round}: the session is broken: {e:#}"));
        let which = if s.profile == sessions[0].profile {
            0
        } else {
            1
        };
        assert_eq!(s.profile, sessions[which].profile, "round {round}");
        assert_eq!(
            s.frames, sessions[which].frames,
            "round {round}: frames of the other version"
        );
        assert_eq!(
            s.detections, sessions[which].detections,
            "round {round}: detections of the other version"
        );
    }
    // The next save clears what the killed writers left behind.
    session::save_profile(&dir.path().join("profile.toml"), &profiles[0]).unwrap();
    let mut top: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    top.sort();
    assert_eq!(top, ["profile.toml", "ready", "sessions"], "{top:?}");
    // Nothing but the session folder is left in the sessions folder.
    let leftovers: Vec<String> = std::fs::read_dir(dir.path().join("sessions"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(leftovers, ["run"], "{leftovers:?}");
}
