//! Memory from the OS: the process's peak resident set (VmHWM in /proc/self/status on Linux, else
//! getrusage's ru_maxrss), resetting it (/proc/self/clear_refs, "5"), the memory available
//! (MemAvailable in /proc/meminfo), and the early "needs about X GB, Y GB available" check.

use anyhow::{Result, bail};

/// Peak resident bytes per primitive of `kdsample build` (scene loaded, tree built, the whole process),
/// measured on builtin:sphereflake:5 (48.4M triangles) and builtin:city:384 (45.0M); see README's
/// "Memory". Used only for the early check, with the largest measured figure.
pub const BUILD_BYTES_PER_PRIMITIVE: f64 = 260.0;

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

/// Resets the peak resident set to the current one (Linux 4.0+, where /proc/self/clear_refs is
/// writable); false where it is not, and the peak stays the process's.
pub fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", b"5").is_ok()
}

/// MemAvailable in bytes (Linux only).
pub fn available_bytes() -> Option<u64> {
    proc_kb("/proc/meminfo", "MemAvailable")
}

/// Bytes a build of `primitives` is expected to need at its peak, the whole process.
pub fn build_estimate(primitives: u64) -> f64 {
    primitives as f64 * BUILD_BYTES_PER_PRIMITIVE
}

fn gb(b: f64) -> String {
    format!("{:.1} GB", b / 1e9)
}

/// Fails early when building `primitives` primitives of `what` would not fit: the estimate, less what
/// this process already holds (`held`, counted in the estimate), against MemAvailable. Passes where
/// the OS does not say (no /proc/meminfo) or when KDSAMPLE_MEMORY_CHECK=off.
pub fn check_fits(what: &str, primitives: u64, held: u64) -> Result<()> {
    if std::env::var(CHECK_ENV).is_ok_and(|v| v == "off") {
        return Ok(());
    }
    let Some(avail) = available_bytes() else { return Ok(()) };
    let need = build_estimate(primitives);
    if need - held as f64 > avail as f64 {
        bail!(
            "{what} needs about {} to build ({primitives} primitives x {BUILD_BYTES_PER_PRIMITIVE:.0} bytes at peak, \
             measured), {} available (MemAvailable{}); use a smaller scene or a larger machine \
             ({CHECK_ENV}=off skips this check)",
            gb(need),
            gb(avail as f64),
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
        if let (Some(peak), Some(now)) = (peak_rss_bytes(), rss_bytes()) {
            assert!(peak >= now && now > 0, "{peak} {now}");
        }
    }

    #[test]
    fn a_scene_far_past_memory_fails_with_the_estimate() {
        if available_bytes().is_none() || std::env::var(CHECK_ENV).is_ok() {
            return;
        }
        let e = check_fits("builtin:huge", 1 << 40, 0).unwrap_err().to_string();
        assert!(e.contains("needs about") && e.contains("GB available"), "{e}");
        assert!(check_fits("builtin:small", 1000, 0).is_ok());
    }
}
