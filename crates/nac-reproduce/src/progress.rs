//! Progress reports of a long study, for a caller that shows them (the command line draws
//! bars; a test or a library user passes [`Silent`]).

/// Receives a study's progress: stages of counted items, ticked as they finish (from any
/// thread: the studies tick from their parallel workers).
pub trait Progress: Sync {
    /// A stage of `total` items named `what` begins (ending the previous stage, if any).
    fn stage(&self, total: usize, what: &str);
    /// One more item of the current stage is done.
    fn tick(&self);
    /// The current stage is over.
    fn finish(&self);
}

/// Progress that is not shown.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {
    fn stage(&self, _total: usize, _what: &str) {}
    fn tick(&self) {}
    fn finish(&self) {}
}
