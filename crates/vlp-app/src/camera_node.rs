//! The camera node's schedule: which frame to publish next and when, for
//! frames read from files (one every `1 / fps` seconds) or rendered from a
//! scenario (at its own frame times), once through or over and over. The
//! node asks for the next slot, reads or renders that frame, waits until
//! its time and publishes it stamped at the start plus that time; a frame
//! that cannot be read is skipped and the schedule goes on. No clock is
//! read here: times are seconds from the node's start.

/// One frame to publish: its index among the frames, and its time from
/// the node's start, seconds (later passes go on from the last).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slot {
    /// The frame's index.
    pub index: usize,
    /// When it is due, and its stamp less the start's, seconds.
    pub at_s: f64,
}

/// The frames' times within one pass, and what comes after the last.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    offsets_s: Vec<f64>,
    pass_s: f64,
    repeat: bool,
    pass_start_s: f64,
    next: usize,
}

impl Schedule {
    /// `count` files, one every `1 / fps` seconds; a pass lasts
    /// `count / fps`. `fps` must be positive (the node's settings check it).
    pub fn files(count: usize, fps: f64, repeat: bool) -> Self {
        Self {
            offsets_s: (0..count).map(|i| i as f64 / fps).collect(),
            pass_s: count as f64 / fps,
            repeat,
            pass_start_s: 0.0,
            next: 0,
        }
    }

    /// Frames at their own times (a scenario's, seconds, in order), from
    /// the first; a pass lasts from the first to the last plus one frame's
    /// step (`1 / fps` for a single frame).
    pub fn timed(times_s: &[f64], fps: f64, repeat: bool) -> Self {
        let (first, last) = (
            times_s.first().copied().unwrap_or(0.0),
            times_s.last().copied().unwrap_or(0.0),
        );
        let step = if times_s.len() > 1 {
            (last - first) / (times_s.len() - 1) as f64
        } else {
            1.0 / fps
        };
        Self {
            offsets_s: times_s.iter().map(|t| t - first).collect(),
            pass_s: last - first + step,
            repeat,
            pass_start_s: 0.0,
            next: 0,
        }
    }

    /// Frames in one pass.
    pub fn len(&self) -> usize {
        self.offsets_s.len()
    }

    /// No frames at all.
    pub fn is_empty(&self) -> bool {
        self.offsets_s.is_empty()
    }

    /// The next frame to publish, or `None` when the frames are done (never,
    /// with `repeat` and at least one frame).
    pub fn next_slot(&mut self) -> Option<Slot> {
        if self.next == self.offsets_s.len() {
            if !self.repeat || self.offsets_s.is_empty() {
                return None;
            }
            self.next = 0;
            self.pass_start_s += self.pass_s;
        }
        let index = self.next;
        self.next += 1;
        Some(Slot {
            index,
            at_s: self.pass_start_s + self.offsets_s[index],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn take(s: &mut Schedule, n: usize) -> Vec<(usize, f64)> {
        std::iter::from_fn(|| s.next_slot())
            .take(n)
            .map(|s| (s.index, s.at_s))
            .collect()
    }

    #[test]
    fn files_are_paced_by_the_rate_and_end_without_repeat() {
        let mut s = Schedule::files(3, 10.0, false);
        assert_eq!(take(&mut s, 10), vec![(0, 0.0), (1, 0.1), (2, 0.2)]);
        assert_eq!(s.next_slot(), None);
    }

    #[test]
    fn a_repeated_pass_goes_on_from_the_last_stamp() {
        let mut s = Schedule::files(2, 4.0, true);
        assert_eq!(
            take(&mut s, 5),
            vec![(0, 0.0), (1, 0.25), (0, 0.5), (1, 0.75), (0, 1.0)]
        );
        // A scenario's own times, from its first frame.
        let mut s = Schedule::timed(&[3.0, 3.1, 3.2], 15.0, true);
        let got = take(&mut s, 4);
        assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), vec![0, 1, 2, 0]);
        assert!(
            (got[3].1 - 0.3).abs() < 1e-12 && (got[2].1 - 0.2).abs() < 1e-12,
            "{got:?}"
        );
        // One frame: a pass of one step at the node's rate.
        let mut s = Schedule::timed(&[7.0], 5.0, true);
        assert_eq!(take(&mut s, 3), vec![(0, 0.0), (0, 0.2), (0, 0.4)]);
    }

    #[test]
    fn no_frames_is_done_at_once_even_repeated() {
        assert_eq!(Schedule::files(0, 10.0, true).next_slot(), None);
        assert_eq!(Schedule::timed(&[], 10.0, true).next_slot(), None);
        assert!(Schedule::files(0, 10.0, false).is_empty());
    }
}
