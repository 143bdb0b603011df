//! Frames processed in parallel and handed on in their order, as a stream.
//!
//! `vlp locate` and `vlp track` read, decode (and search) frames on worker
//! threads and write (or track) them in input order on the calling thread.
//! Each worker takes the next frame as soon as it is free, and the caller
//! takes each result as soon as the ones before it are in: no batch waits
//! for its slowest frame, and the caller's in-order work overlaps the
//! workers' decoding. At most `window` frames are in flight, so memory does
//! not grow with the stream.

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Mutex, mpsc};

/// The worker threads stopped before the stream ended (they cannot, but
/// for a panic outside `work`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the worker threads stopped")]
pub struct WorkersStopped;

/// Runs `work` on each item of `source` on `workers` threads (each with its
/// own state from `init`), with at most `window` items (at least one)
/// started and not yet consumed, and gives each item's label with its result to
/// `consume` on the calling thread, in the source's order, each as soon as
/// it and those before it are done (a source that blocks, a camera, does
/// not hold back the results already in). An item is a label `M` (a
/// frame's name and time: the worker sees it, the consumer gets it back)
/// and a payload `P` that the worker takes (a path, or a frame already in
/// memory, moved and never copied). A `work` that panics gives that item
/// an `Err` with the panic's message (its worker starts again from
/// `init`), so one frame cannot stop the stream. An error from `consume`
/// stops it: the frames in flight are finished and dropped, and the error
/// is returned.
pub fn ordered<M, P, T, W, E>(
    source: impl Iterator<Item = (M, P)>,
    workers: usize,
    window: usize,
    init: impl Fn() -> W + Sync,
    work: impl Fn(&mut W, &M, P) -> T + Sync,
    mut consume: impl FnMut(M, Result<T, String>) -> Result<(), E>,
) -> Result<(), E>
where
    M: Send,
    P: Send,
    T: Send,
    E: From<WorkersStopped>,
{
    let (workers, window) = (workers.max(1), window.max(1));
    let (job_tx, job_rx) = mpsc::channel::<(usize, M, P)>();
    let job_rx = Mutex::new(job_rx);
    let (done_tx, done_rx) = mpsc::channel::<(usize, M, Result<T, String>)>();
    std::thread::scope(|scope| {
        for _ in 0..workers {
            let done_tx = done_tx.clone();
            let (job_rx, init, work) = (&job_rx, &init, &work);
            scope.spawn(move || {
                let mut state = init();
                loop {
                    // The lock is held only while waiting for the next job.
                    let next = match job_rx.lock() {
                        Ok(rx) => rx.recv(),
                        Err(_) => return,
                    };
                    let Ok((i, label, payload)) = next else { return };
                    let result =
                        catch_unwind(AssertUnwindSafe(|| work(&mut state, &label, payload))).map_err(|panic| {
                            // The state may be half-updated: start it again.
                            state = init();
                            let why = panic
                                .downcast_ref::<&str>()
                                .map(|s| s.to_string())
                                .or_else(|| panic.downcast_ref::<String>().cloned())
                                .unwrap_or_else(|| "no message".into());
                            format!("internal error (a bug: please report it): the worker panicked: {why}")
                        });
                    if done_tx.send((i, label, result)).is_err() {
                        return;
                    }
                }
            });
        }
        drop(done_tx);
        let mut source = source.fuse();
        let mut waiting = BTreeMap::new();
        let (mut sent, mut next, mut exhausted) = (0usize, 0usize, false);
        let outcome = 'stream: loop {
            // The results that are in, handed on in order, before anything
            // waits: a live source (a camera) blocks in `next`, and its
            // frames must not wait for the window to fill.
            while let Ok((i, label, result)) = done_rx.try_recv() {
                waiting.insert(i, (label, result));
            }
            while let Some((label, result)) = waiting.remove(&next) {
                next += 1;
                if let Err(e) = consume(label, result) {
                    break 'stream Err(e);
                }
            }
            if !exhausted && sent - next < window {
                match source.next() {
                    Some((label, payload)) => {
                        if job_tx.send((sent, label, payload)).is_err() {
                            break Err(WorkersStopped.into());
                        }
                        sent += 1;
                        continue;
                    }
                    None => exhausted = true,
                }
            }
            if next == sent {
                break Ok(());
            }
            // The window is full, or the source is done: wait for a result.
            match done_rx.recv() {
                Ok((i, label, result)) => {
                    waiting.insert(i, (label, result));
                }
                Err(_) => break Err(WorkersStopped.into()),
            }
        };
        // Closing the job channel lets the workers finish.
        drop(job_tx);
        outcome
    })
}

/// The number of worker threads: `jobs`, or all cores when it is `None`
/// or 0.
pub fn workers(jobs: Option<usize>) -> usize {
    match jobs {
        Some(n) if n > 0 => n,
        _ => std::thread::available_parallelism().map_or(1, |n| n.get()),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use anyhow::bail;

    #[test]
    fn results_come_in_the_source_order_whatever_the_workers_take() {
        for workers in [1, 2, 3, 8] {
            let mut seen = Vec::new();
            ordered(
                (0..200u64).map(|i| (i, i)),
                workers,
                4 * workers,
                || (),
                |_, _, i| {
                    // Uneven work, so that results finish out of order.
                    std::thread::sleep(std::time::Duration::from_micros((i * 7919) % 13 * 50));
                    i * i
                },
                |i, r| {
                    seen.push((i, r.unwrap()));
                    anyhow::Ok(())
                },
            )
            .unwrap();
            assert_eq!(
                seen,
                (0..200u64).map(|i| (i, i * i)).collect::<Vec<_>>(),
                "{workers} workers"
            );
        }
    }

    #[test]
    fn a_panicking_item_is_an_error_and_the_stream_goes_on() {
        let mut seen = Vec::new();
        // The panic's message on stderr is expected here.
        ordered(
            (0..20u32).map(|i| (i, i)),
            2,
            8,
            || 0u32,
            |calls, _, i| {
                *calls += 1;
                assert!(i != 7, "item seven");
                i
            },
            |i, r| {
                seen.push((i, r.map_err(|e| e.contains("item seven"))));
                anyhow::Ok(())
            },
        )
        .unwrap();
        assert_eq!(seen.len(), 20);
        for (i, r) in seen {
            assert_eq!(r, if i == 7 { Err(true) } else { Ok(i) });
        }
    }

    #[test]
    fn an_error_of_the_consumer_stops_the_stream_and_is_returned() {
        let mut taken = 0;
        let outcome = ordered(
            (0..1_000_000u32).map(|i| (i, ())),
            2,
            8,
            || (),
            |_, &i, ()| i,
            |i, _| {
                taken += 1;
                if i == 10 {
                    bail!("stdout closed")
                } else {
                    anyhow::Ok(())
                }
            },
        );
        assert_eq!(outcome.unwrap_err().to_string(), "stdout closed");
        assert_eq!(taken, 11);
    }

    #[test]
    fn no_more_than_the_window_is_in_flight() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        let started = AtomicUsize::new(0);
        let mut worst = 0;
        ordered(
            (0..500usize).map(|i| (i, ())),
            3,
            5,
            || (),
            |_, _, ()| started.fetch_add(1, Ordering::SeqCst),
            |i, _| {
                // Items started but not yet consumed (this one included).
                worst = worst.max(started.load(Ordering::SeqCst) - i);
                anyhow::Ok(())
            },
        )
        .unwrap();
        assert!(worst <= 5, "{worst} in flight for a window of 5");
    }

    #[test]
    fn a_slow_source_s_results_are_handed_on_without_waiting_for_the_window() {
        use std::cell::Cell;
        // A camera: each frame comes 20 ms after the last; the work is quick.
        let produced = Cell::new(0usize);
        let camera = (0..15usize).inspect(|_| {
            std::thread::sleep(std::time::Duration::from_millis(20));
            produced.set(produced.get() + 1);
        });
        let mut worst = 0;
        ordered(
            camera.map(|i| (i, ())),
            2,
            8,
            || (),
            |_, &i, ()| i,
            |i, _| {
                // Frames read from the camera but not yet handed on.
                worst = worst.max(produced.get() - i);
                anyhow::Ok(())
            },
        )
        .unwrap();
        // Not the window's 8: a frame waits for at most the next one or two.
        assert!(worst <= 3, "a frame waited for {worst} frames");
    }

    #[test]
    fn a_payload_is_moved_to_its_worker_not_copied() {
        // A camera's frame is megabytes: its buffer must reach the worker as it is.
        let mut moved = 0;
        ordered(
            (0..50usize).map(|i| {
                let frame = vec![i as u8; 4096];
                (frame.as_ptr() as usize, frame)
            }),
            2,
            8,
            || (),
            |_, &at, frame: Vec<u8>| frame.as_ptr() as usize == at,
            |_, same| {
                moved += usize::from(same.unwrap());
                anyhow::Ok(())
            },
        )
        .unwrap();
        assert_eq!(moved, 50);
    }
}
