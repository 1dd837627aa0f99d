//! Memory from the OS: the process's peak resident set (VmHWM in /proc/self/status on Linux, else
//! getrusage's ru_maxrss), resetting it (/proc/self/clear_refs, "5"), the memory available
//! (MemAvailable in /proc/meminfo), and the early "needs about X GB, Y GB available" check.

use anyhow::{Result, bail};
use kdsample::scene::PrimKind;

/// Peak resident bytes per primitive of `kdsample build` (the whole process: scene loaded, tree built),
/// measured with `/usr/bin/time -v` and `build --json`'s `peak_rss_bytes` (README, "Memory"):
/// triangles 155-170 bytes from 5M to 48M triangles (builtin:city:128 to builtin:sphereflake:5), 180
/// here for a margin (small scenes need more per triangle, 260 at 1M, but fit anywhere); points and
/// corners on builtin:tetra:9 (214 bytes per point with its triangle mesh loaded, 99 per corner).
pub fn bytes_per_primitive(kind: PrimKind) -> f64 {
    match kind {
        PrimKind::Triangles => 180.0,
        PrimKind::Points => 220.0,
        PrimKind::Corners => 100.0,
    }
}

/// Set to `off` to skip the check (an estimate can be wrong; the OS will then decide).
pub const CHECK_ENV: &str = "KDSAMPLE_MEMORY_CHECK";

/// A field of /proc/self/status or /proc/meminfo in bytes (`Name:   1234 kB`).
fn proc_kb(file: &str, name: &str) -> Option<u64> {
    let text = std::fs::read_to_string(file).ok()?;
    let line = text.lines().find(|l| l.starts_with(name) && l[name.len()..].starts_with(':'))?;
    let kb: u64 = line[name.len() + 1..].split_whitespace().next()?.parse().ok()?;
    Some(kb * 1024)
}

/// The process's peak resident set in bytes since it started or since the last [`reset_peak_rss`].
pub fn peak_rss_bytes() -> Option<u64> {
    if let Some(b) = proc_kb("/proc/self/status", "VmHWM") {
        return Some(b);
    }
    ru_maxrss()
}

/// The current resident set in bytes (Linux only).
pub fn rss_bytes() -> Option<u64> {
    proc_kb("/proc/self/status", "VmRSS")
}

#[cfg(unix)]
fn ru_maxrss() -> Option<u64> {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return None;
    }
    // Kilobytes on Linux and the BSDs, bytes on macOS.
    let scale = if cfg!(target_os = "macos") { 1 } else { 1024 };
    Some(u.ru_maxrss as u64 * scale)
}

#[cfg(not(unix))]
fn ru_maxrss() -> Option<u64> {
    None
}

/// CPU seconds the process has used so far, user and system, over all its threads (`None` where
/// getrusage is missing). Divided by a wall time, it is the mean number of busy threads.
#[cfg(unix)]
pub fn process_cpu_seconds() -> Option<f64> {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return None;
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    Some(secs(u.ru_utime) + secs(u.ru_stime))
}

#[cfg(not(unix))]
pub fn process_cpu_seconds() -> Option<f64> {
    None
}

/// The mean number of busy threads while `f` ran: CPU seconds over wall seconds (`None` without
/// getrusage or for a run too short to tell).
pub fn busy_threads<T>(f: impl FnOnce() -> T) -> (T, Option<f64>) {
    let (c0, t0) = (process_cpu_seconds(), std::time::Instant::now());
    let out = f();
    let wall = t0.elapsed().as_secs_f64();
    let busy = match (c0, process_cpu_seconds()) {
        (Some(a), Some(b)) if wall > 1e-3 => Some((b - a) / wall),
        _ => None,
    };
    (out, busy)
}

/// Resets the peak resident set to the current one (Linux 4.0+, where /proc/self/clear_refs is
/// writable); false where it is not, and the peak stays the process's.
pub fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", b"5").is_ok()
}

/// Overrides MemAvailable (bytes) for the check: what-if runs, and tests of the error on any machine.
pub const AVAILABLE_ENV: &str = "KDSAMPLE_MEMORY_AVAILABLE";

/// MemAvailable in bytes (Linux only), or KDSAMPLE_MEMORY_AVAILABLE when set.
pub fn available_bytes() -> Option<u64> {
    if let Some(b) = std::env::var(AVAILABLE_ENV).ok().and_then(|v| v.trim().parse().ok()) {
        return Some(b);
    }
    proc_kb("/proc/meminfo", "MemAvailable")
}

/// Bytes a build of `primitives` of `kind` is expected to need at its peak, the whole process.
pub fn build_estimate(kind: PrimKind, primitives: u64) -> f64 {
    primitives as f64 * bytes_per_primitive(kind)
}

fn gb(b: f64) -> String {
    format!("{:.1} GB", b / 1e9)
}

/// Fails early when building `primitives` primitives of `what` would not fit: the estimate, less what
/// this process already holds (`held`, counted in the estimate), against MemAvailable. Passes where
/// the OS does not say (no /proc/meminfo) or when KDSAMPLE_MEMORY_CHECK=off.
pub fn check_fits(what: &str, kind: PrimKind, primitives: u64, held: u64) -> Result<()> {
    if std::env::var(CHECK_ENV).is_ok_and(|v| v == "off") {
        return Ok(());
    }
    let Some(avail) = available_bytes() else { return Ok(()) };
    let need = build_estimate(kind, primitives);
    let per = bytes_per_primitive(kind);
    if need - held as f64 > avail as f64 {
        bail!(
            "{what} needs about {} to build ({primitives} {kind} x {per:.0} bytes at peak, measured), {} available ({}{}); use a smaller scene or a larger machine \
             ({CHECK_ENV}=off skips this check)",
            gb(need),
            gb(avail as f64),
            if std::env::var(AVAILABLE_ENV).is_ok() { AVAILABLE_ENV } else { "MemAvailable" },
            if held > 0 { format!(", plus {} this process holds", gb(held as f64)) } else { String::new() }
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_is_at_least_the_current_resident_set() {
        // The resident set first: it can grow between the two reads (other tests' threads allocate).
        let now = rss_bytes();
        if let (Some(peak), Some(now)) = (peak_rss_bytes(), now) {
            assert!(peak + (1 << 20) >= now && now > 0, "{peak} {now}");
        }
    }

    #[test]
    fn a_scene_far_past_memory_fails_with_the_estimate() {
        if available_bytes().is_none() || std::env::var(CHECK_ENV).is_ok() {
            return;
        }
        let e = check_fits("builtin:huge", PrimKind::Triangles, 1 << 40, 0).unwrap_err().to_string();
        assert!(e.contains("needs about") && e.contains("GB available"), "{e}");
        assert!(check_fits("builtin:small", PrimKind::Triangles, 1000, 0).is_ok());
    }
}
