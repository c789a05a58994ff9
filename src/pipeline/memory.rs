//! Memory accounting shared by every object session of a process: one atomic counter of
//! the bytes all sessions hold, charged *before* a frame's blocks are allocated. A session
//! that is busy fusing still counts (nothing is skipped because it is locked), and two frames
//! fused at once on two sessions cannot both take the last megabytes.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// The process-wide pool that sessions charge their memory to.
#[derive(Debug)]
pub struct MemoryPool {
    used_bytes: AtomicU64,
    limit_bytes: u64,
}

impl MemoryPool {
    /// A pool of `limit_bytes`.
    pub fn new(limit_bytes: u64) -> Arc<MemoryPool> {
        Arc::new(MemoryPool {
            used_bytes: AtomicU64::new(0),
            limit_bytes,
        })
    }

    /// A pool without a limit (offline use: the CLI and the evaluation).
    pub fn unlimited() -> Arc<MemoryPool> {
        MemoryPool::new(u64::MAX)
    }

    /// Bytes charged by every session right now.
    pub fn used_bytes(&self) -> u64 {
        self.used_bytes.load(Ordering::Acquire)
    }

    /// The pool's limit.
    pub fn limit_bytes(&self) -> u64 {
        self.limit_bytes
    }

    /// Charges `bytes` if they fit under the limit; on refusal returns what is in use.
    pub fn try_charge(&self, bytes: u64) -> Result<(), u64> {
        let mut used = self.used_bytes.load(Ordering::Acquire);
        loop {
            let next = used.saturating_add(bytes);
            if next > self.limit_bytes {
                return Err(used);
            }
            match self.used_bytes.compare_exchange_weak(
                used,
                next,
                Ordering::AcqRel,
                Ordering::Acquire,
            ) {
                Ok(_) => return Ok(()),
                Err(now) => used = now,
            }
        }
    }

    /// Charges `bytes` whatever the limit (memory that already exists and must be counted).
    pub fn charge(&self, bytes: u64) {
        self.used_bytes.fetch_add(bytes, Ordering::AcqRel);
    }

    /// Returns `bytes` to the pool.
    pub fn release(&self, bytes: u64) {
        let _ = self
            .used_bytes
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |used| {
                Some(used.saturating_sub(bytes))
            });
    }
}

/// The limits one session fuses under.
#[derive(Debug, Clone)]
pub struct MemoryBudget {
    /// Bytes one session may hold (grid, observations, cached perception).
    pub max_session_bytes: u64,
    /// Blocks one frame may allocate.
    pub max_blocks_per_frame: usize,
    /// The pool every session charges.
    pub pool: Arc<MemoryPool>,
}

impl MemoryBudget {
    /// No limit at all (offline use).
    pub fn unlimited() -> MemoryBudget {
        MemoryBudget {
            max_session_bytes: u64::MAX,
            max_blocks_per_frame: usize::MAX,
            pool: MemoryPool::unlimited(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn charges_never_pass_the_limit_even_from_many_threads() {
        let pool = MemoryPool::new(1000);
        std::thread::scope(|s| {
            for _ in 0..8 {
                s.spawn(|| {
                    for _ in 0..100 {
                        let _ = pool.try_charge(7);
                    }
                });
            }
        });
        assert!(pool.used_bytes() <= 1000);
        assert!(pool.used_bytes() > 1000 - 7);
        assert_eq!(pool.try_charge(7), Err(pool.used_bytes()));
        pool.release(pool.used_bytes());
        assert_eq!(pool.used_bytes(), 0);
        pool.release(5);
        assert_eq!(pool.used_bytes(), 0);
    }
}
