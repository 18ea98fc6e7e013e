//! A termination request that no later signal clears.
//!
//! iceoryx2 0.10 reports SIGTERM and SIGINT through `Node::wait`, but its handler keeps only
//! the *last* signal received, in one slot that every check also empties. A SIGCONT arriving
//! after a SIGTERM (the launcher continues a stopped child so that it can act on its SIGTERM)
//! overwrites it, and a process that polls once per period may never see the SIGTERM: it is
//! then killed after the grace time, and the controller loses its final checkpoint.
//! [`Termination`] keeps its own flag for SIGTERM and SIGINT, set by a handler chained with
//! iceoryx2's, and nothing ever clears it.
//!
//! ```no_run
//! use std::time::Duration;
//! use iceoryx2::prelude::*;
//! use ipc_types::termination::Termination;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let node = NodeBuilder::new().create::<ipc::Service>()?;
//! let stop = Termination::register(&node)?;
//! while stop.wait(&node, Duration::from_millis(100)) {
//!     // one period of work
//! }
//! # Ok(())
//! # }
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::prelude::*;

/// SIGTERM or SIGINT received, at any time since [`Termination::register`].
#[derive(Debug, Clone)]
pub struct Termination {
    flag: Arc<AtomicBool>,
}

impl Termination {
    /// Installs the flag's handler for SIGTERM and SIGINT, chained with iceoryx2's (whose own
    /// handler is installed first, through one `wait` of `node`, so that it cannot later replace
    /// this one).
    pub fn register(node: &Node<ipc::Service>) -> std::io::Result<Self> {
        let early = node.wait(Duration::ZERO).is_err();
        let flag = Arc::new(AtomicBool::new(early));
        for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
            signal_hook::flag::register(signal, Arc::clone(&flag))?;
        }
        Ok(Self { flag })
    }

    /// Whether SIGTERM or SIGINT has arrived.
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// Waits on `node` up to `timeout` and tells whether to go on: `false` once a termination
    /// was requested, whatever signal came after it.
    pub fn wait(&self, node: &Node<ipc::Service>, timeout: Duration) -> bool {
        let interrupted = node.wait(timeout).is_err();
        if interrupted {
            self.flag.store(true, Ordering::SeqCst);
        }
        !self.requested()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use signal_hook::low_level::raise;

    #[test]
    fn a_sigterm_followed_by_a_sigcont_is_still_a_termination() {
        let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
        let stop = Termination::register(&node).unwrap();
        assert!(stop.wait(&node, Duration::ZERO));
        raise(signal_hook::consts::SIGTERM).unwrap();
        raise(signal_hook::consts::SIGCONT).unwrap();
        // iceoryx2 alone saw only the SIGCONT: its wait goes on.
        assert!(node.wait(Duration::ZERO).is_ok());
        assert!(stop.requested());
        assert!(!stop.wait(&node, Duration::ZERO));
        assert!(!stop.wait(&node, Duration::ZERO), "sticky");
    }
}
