//! The thread pools of calls that take a thread count: all cores (rayon's global pool) for 0, else a
//! pool of that many threads, made on first use and kept for the next call asking the same count.

use std::sync::{Arc, Mutex};

use rayon::ThreadPool;

use crate::status::{ApiError, ApiResult};

/// Where a call's parallel work runs.
pub(crate) enum Pool {
    Global,
    Own(Arc<ThreadPool>),
}

impl Pool {
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match self {
            Pool::Global => f(),
            Pool::Own(p) => p.install(f),
        }
    }
}

/// More threads than this is a caller's mistake (a count read from garbage), not a machine.
const MAX_THREADS: u32 = 4096;

static POOLS: Mutex<Vec<(u32, Arc<ThreadPool>)>> = Mutex::new(Vec::new());

/// The pool of `threads` threads (0: all cores).
pub(crate) fn pool_for(threads: u32) -> ApiResult<Pool> {
    if threads == 0 {
        return Ok(Pool::Global);
    }
    if threads > MAX_THREADS {
        return Err(ApiError::invalid(format!("threads: {threads} is more than {MAX_THREADS}")));
    }
    // A poisoned lock only means another thread panicked while holding it; the list is still whole.
    let mut pools = POOLS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = pools.iter().find(|(n, _)| *n == threads) {
        return Ok(Pool::Own(p.clone()));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads as usize)
        .build()
        .map_err(|e| ApiError::invalid(format!("threads: cannot start {threads} threads: {e}")))?;
    let pool = Arc::new(pool);
    pools.push((threads, pool.clone()));
    Ok(Pool::Own(pool))
}
