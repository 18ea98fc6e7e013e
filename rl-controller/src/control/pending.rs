//! Accepted decisions waiting for their mission time (`asked_at + modelled latency`).

use ipc_types::validate::AcceptedDecision;
use ipc_types::{LeverDecision, LeverTool};
use serde::{Deserialize, Serialize};

/// One accepted decision and when it applies: what the loop needs of it, as plain data so that
/// the queue is part of the checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pending {
    /// Mission time it takes effect, s.
    pub due_s: f64,
    /// The window it answers.
    pub window: u64,
    /// The tool called.
    #[serde(with = "tool_by_name")]
    pub tool: LeverTool,
    /// The value it sets (None for a keep, and for the resets of the levers other than α).
    pub value: Option<f64>,
    /// Mission time it was asked at, s.
    pub asked_at_s: f64,
    /// The supervisor's measured wall latency, s.
    pub inference_s: f64,
}

impl Pending {
    /// The pending form of `decision`, checked into `accepted`, due at `due_s`.
    pub fn new(due_s: f64, accepted: AcceptedDecision, decision: &LeverDecision) -> Self {
        Self {
            due_s,
            window: accepted.window,
            tool: accepted.tool,
            value: accepted.value,
            asked_at_s: decision.asked_at_s,
            inference_s: decision.latency_s,
        }
    }
}

/// Tools by their stable names (the wire codes stay in `ipc-types`).
mod tool_by_name {
    use ipc_types::LeverTool;
    use serde::{Deserialize, Deserializer, Serializer, de::Error};

    pub fn serialize<S: Serializer>(tool: &LeverTool, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(tool.name())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<LeverTool, D::Error> {
        // In place, not as an owned String (see `checkpoint::borrowed`).
        let name = <&str>::deserialize(d)?;
        LeverTool::from_name(name).ok_or_else(|| D::Error::custom(format!("unknown tool {name:?}")))
    }
}

/// Decisions ordered by due time.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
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

    /// Decisions waiting.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether none is waiting.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(due_s: f64, window: u64) -> Pending {
        let d = LeverDecision::new(LeverTool::Moderate, 0.3, window, 0.0);
        let accepted = AcceptedDecision {
            tool: LeverTool::Moderate,
            value: Some(0.3),
            window,
        };
        Pending::new(due_s, accepted, &d)
    }

    #[test]
    fn releases_in_due_order() {
        let mut q = PendingQueue::default();
        q.push(p(30.0, 2));
        q.push(p(10.0, 1));
        q.push(p(50.0, 3));
        assert!(q.take_due(5.0).is_empty());
        let got: Vec<u64> = q.take_due(30.0).iter().map(|x| x.window).collect();
        assert_eq!(got, [1, 2]);
        assert_eq!(q.take_due(f64::INFINITY).len(), 1);
    }

    #[test]
    fn the_queue_survives_serialisation() {
        let mut q = PendingQueue::default();
        q.push(p(30.0, 2));
        let json = serde_json::to_string(&q).unwrap();
        assert!(json.contains("\"moderate_exploration\""), "{json}");
        let back: PendingQueue = serde_json::from_str(&json).unwrap();
        assert_eq!(back, q);
        let bad = json.replace(LeverTool::Moderate.name(), "explode");
        assert!(serde_json::from_str::<PendingQueue>(&bad).is_err());
    }
}
