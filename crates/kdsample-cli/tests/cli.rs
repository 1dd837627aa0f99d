//! The command line as a user meets it: every flag described in `--help`, progress lines when stderr
//! is piped, output formats chosen by extension, and errors that name the missing folder.

use std::process::Command;

fn kdsample(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args).output().expect("kdsample runs")
}

const COMMANDS: [&str; 7] = ["scenes", "build", "verify", "experiment", "render", "calibrate", "bench"];

#[test]
fn every_flag_of_every_command_has_a_description() {
    for cmd in COMMANDS {
        let o = kdsample(&[cmd, "-h"]);
        assert!(o.status.success(), "{cmd} -h");
        let help = String::from_utf8_lossy(&o.stdout);
        for line in help.lines() {
            let t = line.trim_start();
            // Flags sit in the first columns; a wrapped description's next line is indented further.
            if !t.starts_with('-') || line.len() - t.len() > 8 {
                continue;
            }
            // `  -o, --out <OUT>  Output image` : the flag column, then at least one word.
            let rest = t.split("  ").skip(1).map(str::trim).find(|s| !s.is_empty());
            assert!(rest.is_some(), "`kdsample {cmd}`: flag without a description: {line:?}");
        }
    }
}

#[test]
fn verify_prints_progress_lines_to_a_pipe_and_none_with_quiet() {
    // Sub-second work shows no progress at all.
    let o = kdsample(&["verify", "builtin:tetra:3", "--rays", "200"]);
    assert!(o.status.success());
    assert!(o.stderr.is_empty(), "{}", String::from_utf8_lossy(&o.stderr));
    // Shown at once (KDSAMPLE_PROGRESS_AFTER=0): plain lines to a pipe, the last one at the end.
    let o = Command::new(env!("CARGO_BIN_EXE_kdsample"))
        .args(["verify", "builtin:tetra:3", "--rays", "200"])
        .env("KDSAMPLE_PROGRESS_AFTER", "0")
        .output()
        .expect("run kdsample");
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("verify: rays: 200 / 200 rays (100%)"), "{err}");
    let o = kdsample(&["verify", "builtin:tetra:3", "--rays", "200", "--quiet"]);
    assert!(o.status.success());
    assert!(o.stderr.is_empty(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("verified 200 rays, 0 mismatches"));
}

#[test]
fn render_writes_the_format_its_extension_names() {
    let dir = std::env::temp_dir().join(format!("kdsample-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, magic) in [("a.png", &b"\x89PNG"[..]), ("a.jpg", &b"\xff\xd8\xff"[..]), ("a.JPEG", &b"\xff\xd8\xff"[..])]
    {
        let out = dir.join(name);
        let o = kdsample(&["render", "builtin:tetra:3", "--size", "32x24", "--quiet", "-o", out.to_str().unwrap()]);
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        let bytes = std::fs::read(&out).unwrap();
        assert!(bytes.starts_with(magic), "{name} starts with {:?}", &bytes[..4]);
    }
    let o = kdsample(&["render", "builtin:tetra:3", "--size", "8x8", "-o", dir.join("a.tga").to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("a.tga") && err.contains(".png") && err.contains(".jpg"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn render_into_a_missing_folder_names_the_folder_before_any_work() {
    let o = kdsample(&["render", "builtin:tetra:3", "-o", "/nonexistent-kdsample/dir/y.png"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("folder /nonexistent-kdsample/dir does not exist"), "{err}");
    assert!(!err.contains(".tmp"), "{err}");
}

#[test]
fn heatmap_keeps_the_requested_size_unless_the_legend_goes_below() {
    let dir = std::env::temp_dir().join(format!("kdsample-heat-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (legend, height) in [("inside", 40u32), ("none", 40), ("below", 40 + 24)] {
        let out = dir.join(format!("{legend}.png"));
        let args =
            ["render", "builtin:tetra:3", "--shade", "heatmap", "--size", "64x40", "--legend", legend, "--quiet"];
        let o = Command::new(env!("CARGO_BIN_EXE_kdsample")).args(args).arg("-o").arg(&out).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&out).unwrap()));
        let info = decoder.read_info().unwrap();
        assert_eq!((info.info().width, info.info().height), (64, height), "--legend {legend}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_closed_stdout_ends_every_command_quietly() {
    use std::process::Stdio;
    let dir = std::env::temp_dir().join(format!("kdsample-pipe-{}", std::process::id()));
    let png = dir.join("v.png");
    let out = dir.join("exp");
    let runs: [&[&str]; 7] = [
        &["scenes"],
        &["scenes", "--formats"],
        &["build", "builtin:tetra:3", "--quiet"],
        &["build", "builtin:tetra:3", "--json"],
        &["verify", "builtin:tetra:3", "--rays", "100", "--quiet"],
        &["bench", "builtin:tetra:2", "--repeat", "1", "--quiet"],
        &["render", "builtin:tetra:2", "-o", png.to_str().unwrap(), "--size", "16x16", "--quiet"],
    ];
    std::fs::create_dir_all(&dir).unwrap();
    let exp = ["experiment", "builtin:tetra:2", "--quick", "--quiet", "--out", out.to_str().unwrap()];
    for args in runs.iter().copied().chain([&exp[..]]) {
        let mut child = Command::new(env!("CARGO_BIN_EXE_kdsample"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run kdsample");
        drop(child.stdout.take()); // the reader goes away before the first line
        let o = child.wait_with_output().expect("wait");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "kdsample {args:?}: {err}");
        assert!(o.status.success(), "kdsample {args:?}: {:?} {err}", o.status);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn help_fits_100_columns_honours_columns_and_has_an_example() {
    // No COLUMNS and no terminal: 100 columns; COLUMNS narrower than that: its width.
    for (columns, width) in [(None, 100), (Some("100"), 100), (Some("80"), 80)] {
        for cmd in std::iter::once(None).chain(COMMANDS.map(Some)) {
            let mut c = Command::new(env!("CARGO_BIN_EXE_kdsample"));
            c.args(cmd.into_iter().chain(["--help"]));
            match columns {
                Some(w) => c.env("COLUMNS", w),
                None => c.env_remove("COLUMNS"),
            };
            let o = c.output().expect("kdsample runs");
            assert!(o.status.success());
            let text = String::from_utf8_lossy(&o.stdout);
            let name = cmd.unwrap_or("");
            for line in text.lines() {
                let n = line.chars().count();
                assert!(
                    n <= width,
                    "`kdsample {name} --help` at COLUMNS {columns:?}: a line of {n} characters: {line}"
                );
            }
            if let Some(cmd) = cmd {
                let example = text.lines().any(|l| l.starts_with("Example: kdsample "));
                assert!(example, "`kdsample {cmd} --help` has no example");
                assert!(!text.contains(" docs/") || text.contains("https://"), "{cmd}: a docs path without its site");
            }
        }
    }
}
