//! docs/SCALING.md's cluster recipes, run as written against real engines: the Slurm array job and its
//! merge on a one-node Slurm (munged, slurmctld and slurmd started here and stopped by their pids), and
//! the Ray job script on a local Ray cluster (`ray start --head` on loopback, `ray stop` at the end).
//! Each checks the merged results against a single run's rows (timings aside), then stops one task
//! midway and checks that resubmitting it finishes the run and keeps the rows it had written (so only the
//! missing rows ran). Skipped, with a note, where the programs are not installed; `.ci/run` installs
//! them (Debian's slurmctld, slurmd, slurm-client and munge; PyPI's ray[default]).

mod runs;

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use runs::{path_with_kdsample, rows_without_timings};

/// The repository's docs/SCALING.md.
fn scaling_doc() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/SCALING.md");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The fenced block right after `<!-- run by tests/cluster.rs: NAME -->` in docs/SCALING.md.
fn doc_block(name: &str) -> String {
    let doc = scaling_doc();
    let marker = format!("<!-- run by tests/cluster.rs: {name} -->");
    let at = doc.find(&marker).unwrap_or_else(|| panic!("docs/SCALING.md has no {marker}"));
    fenced_after(&doc[at..])
}

/// The body of the first fenced block in `text`.
fn fenced_after(text: &str) -> String {
    let mut lines = text.lines().skip_while(|l| !l.starts_with("```"));
    lines.next().expect("a fenced block");
    let body: Vec<&str> = lines.take_while(|l| !l.starts_with("```")).collect();
    body.join("\n") + "\n"
}

/// The experiment's arguments in the recipes: the Slurm submission's and the Ray run's must agree.
fn recipe_args() -> String {
    let submit = doc_block("slurm submit");
    let at = submit.find("run.sh $N ").expect("the submission runs `run.sh $N ARGS`") + "run.sh $N ".len();
    let slurm = submit[at..at + submit[at..].find(')').expect(")")].to_string();
    let run = doc_block("ray run");
    let at = run.find("ray_sweep.py 3 ").expect("the Ray run is `ray_sweep.py 3 ARGS`") + "ray_sweep.py 3 ".len();
    let ray = run[at..].trim().to_string();
    assert_eq!(slurm, ray, "the Slurm and Ray recipes run different experiments");
    slurm
}

/// `name` on PATH or in the sbin folders (the daemons live there and a user's PATH may lack them).
fn program(name: &str) -> Option<PathBuf> {
    let rest = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&rest)
        .chain(["/usr/sbin", "/sbin", "/usr/local/sbin"].map(PathBuf::from))
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// A fresh folder for one test (removed when the test passes).
fn test_dir(name: &str) -> PathBuf {
    // Short: Ray's and munge's Unix socket paths live under it.
    let dir = PathBuf::from(format!("/tmp/kds-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A free TCP port on loopback (free when asked; the daemons take it a moment later).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn text(o: &Output) -> String {
    format!(
        "status {}\nstdout: {}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Polls `done` every 100 ms until it holds, or panics after `limit` naming `what`.
fn wait_for(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !done() {
        assert!(t0.elapsed() < limit, "timed out after {limit:?} waiting for {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The rows of a results.csv with every column (timings included); empty while the file is absent.
fn raw_rows(path: &Path) -> Vec<Vec<String>> {
    let Ok(mut rd) = csv::Reader::from_path(path) else { return Vec::new() };
    rd.records().map(|r| r.unwrap().iter().map(String::from).collect()).collect()
}

/// The single run's rows (timings emptied), once for all the tests of this file.
fn single_run() -> &'static (Vec<String>, Vec<Vec<String>>) {
    static SINGLE: OnceLock<(Vec<String>, Vec<Vec<String>>)> = OnceLock::new();
    SINGLE.get_or_init(|| {
        let dir = test_dir("single");
        let args = recipe_args();
        let o = Command::new(env!("CARGO_BIN_EXE_kdsample"))
            .args(["experiment"])
            .args(args.split_whitespace())
            .args(["--quiet", "--out"])
            .arg(dir.join("single"))
            .env("KDSAMPLE_MIN_TRACE_SECONDS", "0")
            .output()
            .unwrap();
        assert!(o.status.success(), "the single run: {}", text(&o));
        let rows = rows_without_timings(&dir.join("single/results.csv"));
        assert!(!rows.1.is_empty());
        let _ = std::fs::remove_dir_all(&dir);
        rows
    })
}

/// The merged results of a recipe's run equal the single run's (timings aside).
fn assert_merged_is_the_single_run(work: &Path, what: &str) {
    let (head, rows) = rows_without_timings(&work.join("results/results.csv"));
    let (head_s, rows_s) = single_run();
    assert_eq!(&head, head_s, "{what}: columns");
    assert_eq!(&rows, rows_s, "{what}: the merged shards differ from a single run");
}

/// Every row `before` (timings included) is in `after` as it was: resuming kept them, ran the rest.
fn assert_kept(before: &[Vec<String>], after: &[Vec<String>], what: &str) {
    assert!(
        !before.is_empty() && before.len() < after.len(),
        "{what}: stopped after {} of {} rows",
        before.len(),
        after.len()
    );
    for row in before {
        assert!(after.contains(row), "{what}: a row finished before the stop was run again or lost: {row:?}");
    }
}

/// A daemon this test started: SIGTERM on drop, SIGKILL if it is still there 10 s later.
struct Daemon {
    name: &'static str,
    child: Child,
}

impl Daemon {
    fn spawn(name: &'static str, cmd: &mut Command, log: &Path) -> Daemon {
        let log = std::fs::File::create(log).unwrap();
        let child = cmd
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"));
        Daemon { name, child }
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status();
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(10) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        eprintln!("{} did not stop on SIGTERM within 10 s: killed", self.name);
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn is_root() -> bool {
    Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

/// A one-node Slurm of this machine: munged, slurmctld and slurmd with their own key, sockets, ports,
/// state and logs in `dir`.
struct Slurm {
    dir: PathBuf,
    daemons: Vec<Daemon>,
}

impl Slurm {
    /// Starts the daemons, or None (with a note) where Slurm or munge is not installed or this is not root.
    fn start() -> Option<Slurm> {
        let missing: Vec<&str> = ["munged", "slurmctld", "slurmd", "sbatch", "squeue", "scancel"]
            .into_iter()
            .filter(|p| program(p).is_none())
            .collect();
        if !missing.is_empty() {
            eprintln!(
                "skipped: the Slurm recipe ({} not installed: Debian's slurmctld slurmd slurm-client munge)",
                missing.join(", ")
            );
            return None;
        }
        if !is_root() {
            eprintln!("skipped: the Slurm recipe (slurmd runs jobs as their users, so it needs root)");
            return None;
        }
        let dir = test_dir("slurm");
        for d in ["munge", "state", "spool"] {
            std::fs::create_dir_all(dir.join(d)).unwrap();
        }
        let mut key = vec![0u8; 1024];
        std::fs::File::open("/dev/urandom").unwrap().read_exact(&mut key).unwrap();
        let key_path = dir.join("munge/munge.key");
        std::fs::write(&key_path, key).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&key_path, std::fs::Permissions::from_mode(0o600)).unwrap();
        let m = dir.join("munge");
        let munged = Daemon::spawn(
            "munged",
            Command::new(program("munged").unwrap()).arg("--foreground").arg("--force").args([
                format!("--socket={}", m.join("munge.sock").display()),
                format!("--key-file={}", key_path.display()),
                format!("--pid-file={}", m.join("munged.pid").display()),
                format!("--log-file={}", m.join("munged.log").display()),
                format!("--seed-file={}", m.join("munged.seed").display()),
            ]),
            &m.join("munged.out"),
        );
        let mut slurm = Slurm { dir: dir.clone(), daemons: vec![munged] };
        wait_for("munged's socket", Duration::from_secs(20), || m.join("munge.sock").exists());
        let host = Command::new("hostname").arg("-s").output().unwrap();
        let host = String::from_utf8_lossy(&host.stdout).trim().to_string();
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let mem_mb = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("MemTotal:"))
                    .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
            })
            .map_or(4096, |kb| kb / 1024 * 9 / 10);
        let d = dir.display();
        let conf = format!(
            "ClusterName=kdsample-test\nSlurmctldHost={host}(127.0.0.1)\nSlurmctldPort={}\nSlurmdPort={}\n\
             SlurmUser=root\nSlurmdUser=root\nAuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket={d}/munge/munge.sock\n\
             StateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\nSlurmctldPidFile={d}/slurmctld.pid\n\
             SlurmdPidFile={d}/slurmd.pid\nSlurmctldLogFile={d}/slurmctld.log\nSlurmdLogFile={d}/slurmd.log\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nSelectType=select/cons_tres\n\
             SelectTypeParameters=CR_Core_Memory\nJobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\nJobCompType=jobcomp/none\nMpiDefault=none\n\
             ReturnToService=2\nKillWait=10\n\
             NodeName=kds1 NodeAddr=127.0.0.1 NodeHostname={host} CPUs={cpus} RealMemory={mem_mb} State=UNKNOWN\n\
             PartitionName=test Nodes=kds1 Default=YES MaxTime=INFINITE State=UP\n",
            free_port(),
            free_port()
        );
        std::fs::write(dir.join("slurm.conf"), conf).unwrap();
        let ctld = Daemon::spawn("slurmctld", slurm.cmd("slurmctld").args(["-D", "-i"]), &dir.join("slurmctld.out"));
        slurm.daemons.push(ctld);
        let node = Daemon::spawn("slurmd", slurm.cmd("slurmd").args(["-D", "-N", "kds1"]), &dir.join("slurmd.out"));
        slurm.daemons.push(node);
        let mut state = String::new();
        let t0 = Instant::now();
        while state != "idle" {
            if t0.elapsed() > Duration::from_secs(60) {
                panic!("the Slurm node is {state:?}, not idle, after 60 s:\n{}", slurm.logs());
            }
            std::thread::sleep(Duration::from_millis(200));
            let o = slurm.cmd("sinfo").args(["-h", "-N", "-o", "%T"]).output().unwrap();
            state = String::from_utf8_lossy(&o.stdout).trim().to_string();
        }
        Some(slurm)
    }

    /// A Slurm program run against this cluster (its slurm.conf), with this build's `kdsample` on PATH.
    fn cmd(&self, name: &str) -> Command {
        let mut c = Command::new(program(name).unwrap_or_else(|| PathBuf::from(name)));
        c.env("SLURM_CONF", self.dir.join("slurm.conf"))
            .env("PATH", path_with_kdsample())
            .env("KDSAMPLE_MIN_TRACE_SECONDS", "0");
        c.stdin(Stdio::null());
        c
    }

    /// A docs block run by bash in `work` against this cluster.
    fn bash(&self, work: &Path, code: &str) -> String {
        let o = self.cmd("bash").args(["-euo", "pipefail", "-c", code]).current_dir(work).output().unwrap();
        assert!(o.status.success(), "{code}\n{}", text(&o));
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// `scontrol show job ID`'s `FIELD=value`.
    fn job_field(&self, job: &str, field: &str) -> String {
        let o = self.cmd("scontrol").args(["show", "job", "-o", job]).output().unwrap();
        let s = String::from_utf8_lossy(&o.stdout);
        s.split_whitespace().find_map(|w| w.strip_prefix(&format!("{field}="))).unwrap_or("").to_string()
    }

    /// Waits until no job is pending or running.
    fn wait_idle(&self, limit: Duration) {
        let t0 = Instant::now();
        loop {
            let o = self.cmd("squeue").args(["-h", "-o", "%i %T %r"]).output().unwrap();
            let q = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if q.is_empty() {
                return;
            }
            assert!(t0.elapsed() < limit, "Slurm jobs still queued after {limit:?}:\n{q}\n{}", self.logs());
            std::thread::sleep(Duration::from_millis(250));
        }
    }

    /// The daemons' logs' last lines, for a failure's message.
    fn logs(&self) -> String {
        ["slurmctld.log", "slurmd.log", "slurmctld.out", "slurmd.out", "munge/munged.out"]
            .iter()
            .map(|f| {
                let s = std::fs::read_to_string(self.dir.join(f)).unwrap_or_default();
                let tail: Vec<&str> = s.lines().rev().take(15).collect();
                format!("--- {f}\n{}", tail.into_iter().rev().collect::<Vec<_>>().join("\n"))
            })
            .collect::<Vec<_>>()
            .join("\n")
    }
}

impl Drop for Slurm {
    fn drop(&mut self) {
        // Jobs first (a failed test may leave some), then the daemons in the reverse order of their start.
        let _ = self.cmd("scancel").args(["--user", "root"]).output();
        while let Some(d) = self.daemons.pop() {
            drop(d);
        }
        // A failed test's folder (logs, outputs) is kept for a look.
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// `array A, merge M` as the submission block prints it.
fn job_ids(printed: &str) -> (String, String) {
    let line = printed
        .lines()
        .find(|l| l.starts_with("array "))
        .unwrap_or_else(|| panic!("no `array ...` line in {printed:?}"));
    let (a, m) = line["array ".len()..].split_once(", merge ").expect("array A, merge M");
    (a.trim().to_string(), m.trim().to_string())
}

/// A recipe's working folder with the docs' script in it.
fn work_folder(root: &Path, name: &str, script: &str, code: &str) -> PathBuf {
    let work = root.join(name);
    std::fs::create_dir_all(&work).unwrap();
    std::fs::write(work.join(script), code).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(work.join(script), std::fs::Permissions::from_mode(0o755)).unwrap();
    work
}

#[test]
fn slurm_array_recipe_merges_into_the_single_run_and_resubmitting_finishes_a_cancelled_task() {
    let Some(slurm) = Slurm::start() else { return };
    let (script, submit) = (doc_block("slurm run.sh"), doc_block("slurm submit"));
    let limit = Duration::from_secs(240);

    // The recipe as written: the array, then the merge once every task succeeded.
    let work = work_folder(&slurm.dir, "run1", "run.sh", &script);
    let (_, merge) = job_ids(&slurm.bash(&work, &submit));
    slurm.wait_idle(limit);
    assert_eq!(slurm.job_field(&merge, "JobState"), "COMPLETED", "the merge job\n{}", slurm.logs());
    assert_merged_is_the_single_run(&work, "Slurm");
    for k in 1..=3 {
        assert!(work.join(format!("shards/{k}/results.csv")).is_file(), "shard {k}'s output folder");
    }

    // Task 1 cancelled after its first row: the merge waits for ever, as the docs say; cancel it and
    // submit the same lines again.
    let work = work_folder(&slurm.dir, "run2", "run.sh", &script);
    let (array, merge) = job_ids(&slurm.bash(&work, &submit));
    let csv = work.join("shards/1/results.csv");
    wait_for("task 1's first row", limit, || !raw_rows(&csv).is_empty());
    let o = slurm.cmd("scancel").arg(format!("{array}_1")).output().unwrap();
    assert!(o.status.success(), "scancel: {}", text(&o));
    wait_for("task 1 to end", limit, || {
        let s = slurm.job_field(&format!("{array}_1"), "JobState");
        s == "CANCELLED" || s == "COMPLETED" || s == "FAILED"
    });
    assert_eq!(slurm.job_field(&format!("{array}_1"), "JobState"), "CANCELLED");
    wait_for("the other tasks", limit, || {
        (2..=3).all(|k| slurm.job_field(&format!("{array}_{k}"), "JobState") == "COMPLETED")
    });
    wait_for("the merge's reason DependencyNeverSatisfied", Duration::from_secs(60), || {
        slurm.job_field(&merge, "Reason") == "DependencyNeverSatisfied"
    });
    assert!(!work.join("results").exists(), "the merge ran though a task was cancelled");
    let before = raw_rows(&csv);
    let o = slurm.cmd("scancel").arg(&merge).output().unwrap();
    assert!(o.status.success(), "scancel the merge: {}", text(&o));
    let (_, merge) = job_ids(&slurm.bash(&work, &submit));
    slurm.wait_idle(limit);
    assert_eq!(slurm.job_field(&merge, "JobState"), "COMPLETED", "the second merge job\n{}", slurm.logs());
    assert_kept(&before, &raw_rows(&csv), "Slurm task 1");
    assert_merged_is_the_single_run(&work, "Slurm, resubmitted");
}

/// A local Ray cluster (`ray start --head` on loopback, both cores, its own token and temp folder),
/// stopped with `ray stop` on drop.
struct Ray {
    dir: PathBuf,
    address: String,
    token: String,
}

impl Ray {
    fn start() -> Option<Ray> {
        let importable = Command::new("python3")
            .args(["-c", "import ray.job_submission, ray.dashboard"])
            .output()
            .is_ok_and(|o| o.status.success());
        if program("ray").is_none() || !importable {
            eprintln!("skipped: the Ray recipe (Ray with its dashboard not installed: pip install 'ray[default]')");
            return None;
        }
        let dir = test_dir("ray");
        let mut bytes = [0u8; 16];
        std::fs::File::open("/dev/urandom").unwrap().read_exact(&mut bytes).unwrap();
        let token: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        let dashboard = free_port();
        let ray = Ray { dir: dir.clone(), address: format!("http://127.0.0.1:{dashboard}"), token };
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get()).to_string();
        let o = ray
            .cmd("ray")
            .args([
                "start",
                "--head",
                "--num-cpus",
                &cpus,
                "--node-ip-address",
                "127.0.0.1",
                "--dashboard-host",
                "127.0.0.1",
            ])
            .args(["--include-dashboard", "true", "--disable-usage-stats", "--port", &free_port().to_string()])
            .args(["--dashboard-port", &dashboard.to_string()])
            .arg(format!("--temp-dir={}", dir.join("t").display()))
            .current_dir(&dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "ray start: {}", text(&o));
        Some(ray)
    }

    /// A program run with this cluster's address and token and this build's `kdsample` on PATH.
    fn cmd(&self, name: &str) -> Command {
        let mut c = Command::new(name);
        c.env("RAY_ADDRESS", &self.address)
            .env("RAY_AUTH_TOKEN", &self.token)
            .env("RAY_USAGE_STATS_ENABLED", "0")
            .env("PATH", path_with_kdsample())
            .env("KDSAMPLE_MIN_TRACE_SECONDS", "0")
            .stdin(Stdio::null());
        c
    }
}

impl Drop for Ray {
    fn drop(&mut self) {
        let o = self.cmd("ray").arg("stop").output();
        if !o.as_ref().is_ok_and(|o| o.status.success()) {
            let _ = self.cmd("ray").args(["stop", "--force"]).output();
        }
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// The pid of this build's `kdsample` running `--shard SHARD` in folder `cwd`.
fn shard_process(cwd: &Path, shard: &str) -> Option<u32> {
    let cwd = cwd.canonicalize().ok()?;
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: u32 = e.file_name().to_str()?.parse().ok()?;
        let cmdline = std::fs::read(e.path().join("cmdline")).ok()?;
        let args: Vec<&[u8]> = cmdline.split(|&b| b == 0).collect();
        let is_kdsample = args.first()?.ends_with(b"kdsample");
        let is_shard = args.windows(2).any(|w| w[0] == b"--shard" && w[1] == shard.as_bytes());
        (is_kdsample && is_shard && std::fs::read_link(e.path().join("cwd")).ok()? == cwd).then_some(pid)
    })
}

#[test]
fn ray_job_script_merges_into_the_single_run_and_resubmits_a_killed_shard_with_resume() {
    let Some(ray) = Ray::start() else { return };
    let (script, run) = (doc_block("ray ray_sweep.py"), doc_block("ray run"));
    let limit = Duration::from_secs(240);
    let bash = |work: &Path| {
        ray.cmd("bash")
            .args(["-euo", "pipefail", "-c", &run])
            .current_dir(work)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };

    // The recipe as written.
    let work = work_folder(&ray.dir, "run1", "ray_sweep.py", &script);
    let o = bash(&work).wait_with_output().unwrap();
    assert!(o.status.success(), "ray_sweep.py: {}", text(&o));
    assert_merged_is_the_single_run(&work, "Ray");

    // Shard 1's process killed (SIGKILL, as a lost node or the OOM killer) after its first row: the
    // script submits it again with --resume, which keeps the rows written before and runs the rest.
    let work = work_folder(&ray.dir, "run2", "ray_sweep.py", &script);
    let child = bash(&work);
    let csv = work.join("shards/1/results.csv");
    wait_for("shard 1's first row", limit, || !raw_rows(&csv).is_empty());
    let pid = shard_process(&work, "1/3").expect("shard 1's kdsample process");
    let o = Command::new("kill").args(["-KILL", &pid.to_string()]).output().unwrap();
    assert!(o.status.success(), "kill: {}", text(&o));
    let before = raw_rows(&csv);
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "ray_sweep.py after a kill: {}", text(&o));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("shards [1] failed; submitted again with --resume"), "{}", text(&o));
    assert_kept(&before, &raw_rows(&csv), "Ray shard 1");
    assert_merged_is_the_single_run(&work, "Ray, resubmitted");
}

#[test]
fn the_plan_shown_in_the_docs_is_what_plan_prints() {
    let doc = scaling_doc();
    let at = doc.find("--plan 3\n```").expect("docs/SCALING.md shows `... --plan 3`");
    let line_start = doc[..at].rfind('\n').unwrap() + 1;
    let command = &doc[line_start..at + "--plan 3".len()];
    let shown = fenced_after(&doc[at + "--plan 3\n```".len()..]);
    let args: Vec<&str> = command.split_whitespace().skip(1).collect();
    let o = Command::new(env!("CARGO_BIN_EXE_kdsample")).args(&args).output().unwrap();
    assert!(o.status.success(), "{command}: {}", text(&o));
    assert_eq!(String::from_utf8_lossy(&o.stdout), shown, "{command}");
}
