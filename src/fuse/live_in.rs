//! The cells' streams live, for `fuse --zenoh-connect` and the app's fused view: a subscriber per
//! cell on `/<cell>/detections` (and, when asked, `/<cell>/hands`), each message decoded and its
//! capture stamp moved onto this machine's clock by the cell's offset — the least receipt minus
//! publish time of its recent samples, from rmw_zenoh's attachment ([`ClockOffset`]), so the
//! network's own delay is in it.

use std::collections::BTreeMap;
use std::sync::mpsc::{Receiver, sync_channel};
use std::time::{Duration, Instant};

use super::CellFrame;
use super::clock::ClockOffset;
use super::hands::HandsFrame;
use super::mcap_in::{decode_detections, decode_hands};
use crate::sinks::rmw_zenoh::attachment_source_timestamp_ns;
use crate::sinks::zenoh_pub::{ZenohError, ZenohPublisher, now_unix_ns};

/// Samples waiting to be read before new ones are dropped (the reader is behind: the next one
/// replaces them).
const QUEUE: usize = 1024;

/// One message from a cell, decoded.
#[derive(Debug)]
pub enum Received {
    /// A frame of `/<cell>/detections`.
    Detections(CellFrame),
    /// A frame of `/<cell>/hands`.
    Hands(HandsFrame),
    /// A message that does not decode: skipped.
    Bad {
        /// The topic, `/<cell>/detections` or `/<cell>/hands`.
        topic: String,
        /// What the decoder said.
        error: String,
    },
}

/// (cell, whether `/<cell>/hands`, payload, the publisher's clock at publish, ours at receipt,
/// the receipt's instant)
type Sample = (String, bool, Vec<u8>, Option<i64>, i64, Instant);

/// The subscriptions and each cell's clock offset; they last as long as it does.
pub struct CellStreams {
    rx: Receiver<Sample>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    clocks: BTreeMap<String, ClockOffset>,
}

impl std::fmt::Debug for CellStreams {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CellStreams")
            .field("subscribers", &self.subscribers.len())
            .finish_non_exhaustive()
    }
}

impl CellStreams {
    /// Subscribe to `cells`' detections (and their hands with `hands`) in ROS domain `domain`
    /// on `publisher`'s session.
    ///
    /// # Errors
    /// Zenoh refusing a subscription.
    pub fn subscribe(
        publisher: &ZenohPublisher,
        domain: u32,
        cells: &[String],
        hands: bool,
    ) -> Result<Self, ZenohError> {
        let (tx, rx) = sync_channel::<Sample>(QUEUE);
        let mut subscribers = Vec::new();
        let topics: &[(&str, bool)] = if hands {
            &[("detections", false), ("hands", true)]
        } else {
            &[("detections", false)]
        };
        for cell in cells {
            for &(topic, is_hands) in topics {
                let (tx, name) = (tx.clone(), cell.clone());
                let key = format!("{domain}/{cell}/{topic}/**");
                subscribers.push(publisher.subscribe(&key, move |payload, attachment| {
                    let arrived = Instant::now();
                    let received = i64::try_from(now_unix_ns()).unwrap_or(0);
                    let sent = attachment
                        .as_deref()
                        .and_then(attachment_source_timestamp_ns);
                    // A full queue drops the newest sample: the reader is behind.
                    let _ = tx.try_send((name.clone(), is_hands, payload, sent, received, arrived));
                })?);
            }
        }
        Ok(Self {
            rx,
            subscribers,
            clocks: BTreeMap::new(),
        })
    }

    /// How many subscriptions there are.
    pub fn subscriptions(&self) -> usize {
        self.subscribers.len()
    }

    /// The next message within `timeout`, its stamp on this machine's clock, and when it
    /// arrived at the subscriber (its wait in the queue counts in whatever is timed from it);
    /// `None` when none came.
    pub fn next(&mut self, timeout: Duration) -> Option<(Received, Instant)> {
        let (cell, is_hands, payload, sent_ns, received_ns, arrived) =
            self.rx.recv_timeout(timeout).ok()?;
        let offset_s = sent_ns.map_or(0.0, |s| {
            self.clocks
                .entry(cell.clone())
                .or_default()
                .update(received_ns - s)
        });
        let received = if is_hands {
            match decode_hands(&cell, &payload) {
                Ok(mut h) => {
                    h.frame.stamp_s += offset_s;
                    Received::Hands(h)
                }
                Err(error) => Received::Bad {
                    topic: format!("/{cell}/hands"),
                    error,
                },
            }
        } else {
            match decode_detections(&cell, &payload) {
                Ok(mut f) => {
                    f.stamp_s += offset_s;
                    Received::Detections(f)
                }
                Err(error) => Received::Bad {
                    topic: format!("/{cell}/detections"),
                    error,
                },
            }
        };
        Some((received, arrived))
    }

    /// Cell `cell`'s clock offset against this machine's, seconds (0 before its first stamped
    /// sample).
    pub fn offset_s(&self, cell: &str) -> f64 {
        self.clocks.get(cell).map_or(0.0, ClockOffset::offset_s)
    }

    /// Every cell's clock offset so far.
    pub fn offsets(&self) -> impl Iterator<Item = (&str, f64)> {
        self.clocks.iter().map(|(c, o)| (c.as_str(), o.offset_s()))
    }
}
