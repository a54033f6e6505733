//! The mission-file commands as a user runs them: `mission-items --format
//! qgc-wpl|plan` writes what `mission/missions/gcs/` holds, `mission-file`
//! turns those back into the TOML mission, lists a hand-made sample's items,
//! and refuses a malformed file with the line and column (exit code 2, the
//! message on stderr, nothing on stdout).

mod common;

use std::process::Command;

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(common::autopilot_bin())
        .args(args)
        .current_dir(common::repo())
        .output()
        .expect("autopilot runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn mission_items_writes_the_checked_in_files() {
    for (name, _) in mission::shipped_missions() {
        for (format, ext) in [("qgc-wpl", "waypoints"), ("plan", "plan")] {
            let toml = format!("mission/missions/{name}.toml");
            let (code, out, err) = run(&["mission-items", &toml, "--format", format]);
            assert_eq!(code, 0, "{err}");
            let want = std::fs::read_to_string(
                common::repo().join(format!("mission/missions/gcs/{name}.{ext}")),
            )
            .expect("checked-in file");
            assert_eq!(out, want, "{name}.{ext}");
        }
    }
}

#[test]
fn mission_file_reads_back_the_toml_and_the_samples() {
    let (code, out, err) = run(&[
        "mission-file",
        "mission/missions/gcs/appendix-b-lissajous.plan",
    ]);
    assert_eq!(code, 0, "{err}");
    let back = mission::MissionFile::from_toml_str(&out).expect("TOML");
    let orig = mission::MissionFile::from_path(
        common::repo().join("mission/missions/appendix-b-lissajous.toml"),
    )
    .expect("shipped");
    let kind = |f: &mission::MissionFile| {
        let d = format!("{:?}", f.plan.track.trajectory);
        d.split(['(', ' ', '{']).next().unwrap_or("").to_string()
    };
    assert_eq!(kind(&back), kind(&orig));
    assert!((back.plan.track.duration_s - orig.plan.track.duration_s).abs() < 1e-6);
    assert!((back.plan.takeoff.height_m - orig.plan.takeoff.height_m).abs() < 1e-6);

    for sample in ["sample-mission.waypoints", "sample-mission.plan"] {
        let path = format!("autopilot/tests/data/{sample}");
        let (code, out, err) = run(&["mission-file", &path, "--format", "json"]);
        assert_eq!(code, 0, "{sample}: {err}");
        let rows: Vec<serde_json::Value> = serde_json::from_str(&out).expect("json");
        assert_eq!(rows.len(), 4, "{sample}: 4 items after home");
        assert_eq!(rows[0]["command"], 22, "{sample}: NAV_TAKEOFF first");
        // Not an Appendix B plan: no TOML form, said so, exit 2 (an error).
        let (code, out, err) = run(&["mission-file", &path]);
        assert_eq!(code, 2, "{sample}");
        assert!(
            out.is_empty() && err.contains("not an Appendix B plan"),
            "{err}"
        );
    }
}

#[test]
fn a_malformed_file_is_refused_with_line_and_column() {
    let dir = common::scratch("mission-files-bad");
    let good = std::fs::read_to_string(
        common::repo().join("autopilot/tests/data/sample-mission.waypoints"),
    )
    .expect("sample");
    let cases = [
        (
            "header.waypoints",
            good.replacen("QGC WPL 110", "QGC WPL 100", 1),
            "line 1, column 1",
        ),
        // Item 1's z (1.000000) made NaN: line 3, column 11.
        (
            "nan.waypoints",
            good.replacen("\t1.000000\t1\n", "\tnan\t1\n", 1),
            "line 3, column 11",
        ),
        (
            "cmd.waypoints",
            good.replacen("\t3\t22\t", "\t3\t999\t", 1),
            "line 3, column 4",
        ),
    ];
    for (name, text, want) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).expect("write");
        let p = path.display().to_string();
        let (code, out, err) = run(&["mission-file", &p]);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(out.is_empty(), "{name}: nothing printed: {out}");
        assert!(err.contains(want), "{name}: {err}");
        let (code, _, err) = run(&["fly", &p, "--log-root", &dir.display().to_string()]);
        assert_eq!(code, 2, "{name}: fly refuses it too: {err}");
        assert!(err.contains(want), "{name}: {err}");
    }
}
