//! Accepted α decisions waiting for their mission time (`asked_at + modelled latency`).

use ipc_types::AlphaDecision;
use ipc_types::validate::AcceptedAlpha;

/// One accepted decision and when it applies.
#[derive(Debug, Clone, Copy)]
pub struct Pending {
    /// Mission time it takes effect, s.
    pub due_s: f64,
    /// The validated content.
    pub accepted: AcceptedAlpha,
    /// The message as received.
    pub decision: AlphaDecision,
}

/// Decisions ordered by due time.
#[derive(Debug, Default)]
pub struct PendingQueue {
    items: Vec<Pending>,
}

impl PendingQueue {
    /// Adds a decision.
    pub fn push(&mut self, p: Pending) {
        let at = self.items.partition_point(|q| q.due_s <= p.due_s);
        self.items.insert(at, p);
    }

    /// Removes and returns the decisions due at or before `now_s`, oldest first.
    pub fn take_due(&mut self, now_s: f64) -> Vec<Pending> {
        let n = self.items.partition_point(|q| q.due_s <= now_s);
        self.items.drain(..n).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::AlphaTool;

    fn p(due_s: f64, window: u64) -> Pending {
        let d = AlphaDecision::new(AlphaTool::Moderate, 0.3, window, 0.0);
        Pending {
            due_s,
            accepted: AcceptedAlpha {
                tool: AlphaTool::Moderate,
                alpha: Some(0.3),
                window,
            },
            decision: d,
        }
    }

    #[test]
    fn releases_in_due_order() {
        let mut q = PendingQueue::default();
        q.push(p(30.0, 2));
        q.push(p(10.0, 1));
        q.push(p(50.0, 3));
        assert!(q.take_due(5.0).is_empty());
        let got: Vec<u64> = q.take_due(30.0).iter().map(|x| x.accepted.window).collect();
        assert_eq!(got, [1, 2]);
        assert_eq!(q.take_due(f64::INFINITY).len(), 1);
    }
}
