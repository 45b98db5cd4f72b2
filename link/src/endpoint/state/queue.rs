//! The frames waiting for one stream link's writer.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll, Waker};

use crate::frame::RawFrame;

/// Room for HEARTBEATs queued ahead of a stream link's other frames.
pub(crate) const PRIORITY_QUEUE: usize = 16;

/// A stream link's outgoing frames: HEARTBEATs in a small queue of their
/// own ahead of the rest, each queue bounded; a frame that finds its queue
/// full is dropped (a slow client must not stall the vehicle, nor hold its
/// HEARTBEATs back behind minutes of telemetry).
///
/// The state fills it and the link's writer empties it, each from its own
/// task: it is shared ([`SharedQueue`]), and a writer waiting on an empty
/// queue ([`StreamQueue::poll_pop`]) is woken by the next push.
#[derive(Debug)]
pub(crate) struct StreamQueue {
    bulk: VecDeque<RawFrame>,
    bulk_max: usize,
    priority: VecDeque<RawFrame>,
    writer: Option<Waker>,
}

/// A [`StreamQueue`] shared by the state and a writer.
pub(crate) type SharedQueue = Arc<Mutex<StreamQueue>>;

/// The queue, whatever became of a task that panicked holding it (a queue
/// of frames has no invariant a panic could break).
pub(crate) fn lock(queue: &SharedQueue) -> MutexGuard<'_, StreamQueue> {
    queue.lock().unwrap_or_else(|e| e.into_inner())
}

impl StreamQueue {
    /// Room for `bulk_max` frames (at least one) behind the HEARTBEATs.
    pub(crate) fn new(bulk_max: usize) -> Self {
        Self {
            bulk: VecDeque::new(),
            bulk_max: bulk_max.max(1),
            priority: VecDeque::new(),
            writer: None,
        }
    }

    pub(crate) fn shared(bulk_max: usize) -> SharedQueue {
        Arc::new(Mutex::new(Self::new(bulk_max)))
    }

    /// Queues `frame`, ahead of the rest when it is a HEARTBEAT; false when
    /// its queue is full and it is dropped.
    pub(crate) fn push(&mut self, frame: RawFrame, heartbeat: bool) -> bool {
        let (queue, max) = if heartbeat {
            (&mut self.priority, PRIORITY_QUEUE)
        } else {
            (&mut self.bulk, self.bulk_max)
        };
        if queue.len() >= max {
            return false;
        }
        queue.push_back(frame);
        if let Some(w) = self.writer.take() {
            w.wake();
        }
        true
    }

    /// The next frame to write: HEARTBEATs first.
    pub(crate) fn pop(&mut self) -> Option<RawFrame> {
        self.priority.pop_front().or_else(|| self.bulk.pop_front())
    }

    /// The next frame, or the writer's task woken when one is pushed.
    pub(crate) fn poll_pop(&mut self, cx: &mut Context<'_>) -> Poll<RawFrame> {
        match self.pop() {
            Some(f) => Poll::Ready(f),
            None => {
                if !self
                    .writer
                    .as_ref()
                    .is_some_and(|w| w.will_wake(cx.waker()))
                {
                    self.writer = Some(cx.waker().clone());
                }
                Poll::Pending
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::{MavMessage, SYSTEM_TIME_DATA};
    use crate::Addr;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::task::Wake;

    fn frame(seq: u8) -> RawFrame {
        let msg = MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: 0,
            time_boot_ms: 0,
        });
        RawFrame::encode(Addr::new(1, 1), seq, &msg)
    }

    fn drain(q: &mut StreamQueue) -> Vec<u8> {
        std::iter::from_fn(|| q.pop())
            .map(|f| f.sequence())
            .collect()
    }

    #[test]
    fn heartbeats_go_first_and_each_queue_drops_when_full() {
        let mut q = StreamQueue::new(3);
        let kept: Vec<bool> = (0..5).map(|i| q.push(frame(i), false)).collect();
        assert_eq!(kept, [true, true, true, false, false]);
        assert!(
            q.push(frame(100), true),
            "a full queue still takes a HEARTBEAT"
        );
        assert_eq!(drain(&mut q), [100, 0, 1, 2]);
        let kept = (0..PRIORITY_QUEUE + 2)
            .filter(|&i| q.push(frame(i as u8), true))
            .count();
        assert_eq!(kept, PRIORITY_QUEUE, "HEARTBEATs are bounded too");
    }

    struct Count(AtomicUsize);

    impl Wake for Count {
        fn wake(self: Arc<Self>) {
            self.0.fetch_add(1, Ordering::Relaxed);
        }
    }

    #[test]
    fn a_writer_waiting_on_an_empty_queue_is_woken_by_the_next_push() {
        let woken = Arc::new(Count(AtomicUsize::new(0)));
        let waker = Waker::from(woken.clone());
        let mut cx = Context::from_waker(&waker);
        let mut q = StreamQueue::new(4);
        assert!(q.poll_pop(&mut cx).is_pending());
        assert!(q.push(frame(7), false));
        assert_eq!(woken.0.load(Ordering::Relaxed), 1);
        assert!(matches!(q.poll_pop(&mut cx), Poll::Ready(f) if f.sequence() == 7));
        assert!(q.push(frame(8), false));
        assert_eq!(woken.0.load(Ordering::Relaxed), 1, "woken once per wait");
    }
}
