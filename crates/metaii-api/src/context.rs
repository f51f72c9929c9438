//! The explicit context of a run: parallelism and progress, never process-wide settings.

use optics_core::fft::Parallelism;

/// Reports progress of a long experiment (a CLI draws a bar; the default draws nothing).
pub trait Progress: Sync {
    /// A stage of `total` steps begins.
    fn begin(&self, _label: &str, _total: u64) {}
    /// `n` more steps are done.
    fn advance(&self, _n: u64) {}
    /// The stage is over.
    fn end(&self) {}
}

/// No progress output.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;
impl Progress for Silent {}

/// What every experiment is given besides its request: how to use threads and where to report progress.
/// Results do not depend on `parallelism` (tested for 1 and 2 threads).
#[derive(Clone, Copy)]
pub struct Context<'a> {
    /// Parallelism of the experiment's outer loops (lenses, sweep points, pixel blocks): `Rayon` runs on the
    /// current rayon pool, `Sequential` on the caller's thread alone.
    pub parallelism: Parallelism,
    /// Progress of long stages.
    pub progress: &'a dyn Progress,
    /// The most memory (bytes) a request may need by its estimate before it is refused
    /// ([`crate::memory::check`]); by default half the machine's.
    pub max_memory: u64,
    /// The longest a request may run by its estimate before it is refused, seconds ([`crate::work::check`]);
    /// [`crate::work::DEFAULT_MAX_TIME`] by default, infinite for no limit.
    pub max_time: f64,
}

impl Context<'static> {
    /// The current rayon pool, no progress output.
    pub fn new() -> Self {
        Context {
            parallelism: Parallelism::Rayon,
            progress: &Silent,
            max_memory: crate::memory::machine_limit(),
            max_time: crate::work::DEFAULT_MAX_TIME,
        }
    }
    /// The caller's thread only, no progress output.
    pub fn sequential() -> Self {
        Context {
            parallelism: Parallelism::Sequential,
            progress: &Silent,
            max_memory: crate::memory::machine_limit(),
            max_time: crate::work::DEFAULT_MAX_TIME,
        }
    }
}

impl<'a> Context<'a> {
    /// The same context reporting progress to `progress`.
    pub fn with_progress<'b>(self, progress: &'b dyn Progress) -> Context<'b> {
        Context { parallelism: self.parallelism, progress, max_memory: self.max_memory, max_time: self.max_time }
    }
    /// The same context with another memory limit (bytes).
    pub fn with_max_memory(self, max_memory: u64) -> Self {
        Context { max_memory, ..self }
    }
    /// The same context with another run-time limit (seconds; infinite for none).
    pub fn with_max_time(self, max_time: f64) -> Self {
        Context { max_time, ..self }
    }
}

impl Default for Context<'static> {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for Context<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Context")
            .field("parallelism", &self.parallelism)
            .field("max_memory", &self.max_memory)
            .field("max_time", &self.max_time)
            .finish_non_exhaustive()
    }
}
