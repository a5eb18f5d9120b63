//! Delivery counts per key, from sequence numbers and end-of-stream announcements.

use super::*;

/// Delivery counts of one key.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct KeyTally {
    /// Messages received and accepted.
    pub received: u64,
    /// Messages refused (wrong type, malformed, inconsistent), each logged.
    pub dropped: u64,
    /// Jumps forward in the sequence and the messages they skipped.
    pub gaps: u64,
    /// Messages the gaps skipped, less those that arrived late.
    pub missing: u64,
    /// Messages older than one already received.
    pub reordered: u64,
    /// Messages received again under the sequence number just received.
    pub duplicated: u64,
    /// Messages that came without a sequence number (e.g. through a ROS 2 bridge): received,
    /// but neither gaps nor order can be told for them.
    pub unsequenced: u64,
    #[serde(skip)]
    next: Option<u64>,
}

/// Delivery counts per key: what a sink checks "no loss, no reordering" with.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Tally {
    /// Counts per key (topic).
    pub keys: BTreeMap<String, KeyTally>,
}

impl Tally {
    /// Counts a message received on `topic` with publisher sequence `sequence`; a sequence of
    /// 0 is a new publisher (a new run on the same key) and restarts the count.
    pub fn receive(&mut self, topic: &str, sequence: Option<u64>) {
        let t = self.keys.entry(topic.to_string()).or_default();
        t.received += 1;
        if sequence.is_none() {
            t.unsequenced += 1;
        }
        if let Some(s) = sequence {
            match t.next {
                Some(next) if s > next => {
                    t.gaps += 1;
                    t.missing += s - next;
                }
                Some(next) if s + 1 == next && s != 0 => t.duplicated += 1,
                Some(next) if s < next && s != 0 => {
                    // Late: it fills a gap counted when its successor came.
                    t.reordered += 1;
                    t.missing = t.missing.saturating_sub(1);
                }
                _ => {}
            }
            if t.next.is_none_or(|n| s >= n || s == 0) {
                t.next = Some(s + 1);
            }
        }
    }

    /// Counts a message refused on `topic`.
    pub fn drop(&mut self, topic: &str) {
        self.keys.entry(topic.to_string()).or_default().dropped += 1;
    }

    /// Messages a source said it published but that did not arrive (received or dropped), per key.
    pub fn lost(&self, end: &EndOfStream) -> BTreeMap<String, u64> {
        end.published
            .iter()
            .filter_map(|(key, &n)| {
                let got = self
                    .keys
                    .get(key)
                    .map_or(0, |t| t.received + t.dropped - t.duplicated);
                (n > got).then(|| (key.clone(), n - got))
            })
            .collect()
    }

    /// Messages received over all keys.
    pub fn total_received(&self) -> u64 {
        self.keys.values().map(|t| t.received).sum()
    }

    /// Messages refused over all keys.
    pub fn total_dropped(&self) -> u64 {
        self.keys.values().map(|t| t.dropped).sum()
    }

    /// Sequence gaps over all keys.
    pub fn total_gaps(&self) -> u64 {
        self.keys.values().map(|t| t.gaps).sum()
    }

    /// Late messages over all keys.
    pub fn total_reordered(&self) -> u64 {
        self.keys.values().map(|t| t.reordered).sum()
    }

    /// Duplicated messages over all keys.
    pub fn total_duplicated(&self) -> u64 {
        self.keys.values().map(|t| t.duplicated).sum()
    }

    /// Messages without a sequence number over all keys.
    pub fn total_unsequenced(&self) -> u64 {
        self.keys.values().map(|t| t.unsequenced).sum()
    }
}
