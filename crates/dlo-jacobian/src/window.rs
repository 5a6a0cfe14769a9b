//! The sliding window of (dr, dc) samples.
//!
//! A *sample* is one executed gripper increment `dr` (length `m`, the actuated DOF)
//! and the cable motion `dc` it caused (length `d = 3 N_t`, the tracking points
//! flattened as `[x0, y0, z0, x1, ...]`). The window keeps the last `capacity`
//! samples (`n_max` in the thesis) in ring buffers; once full, a push drops the
//! oldest sample first (first in, first out, as in Algorithm 2, line 15).
//!
//! A push is O(m + d): it copies one sample into the ring. The storage grows as the
//! window fills (doubling, up to `capacity` samples, with a fallible reservation), so
//! a large `capacity` costs nothing until samples arrive; once the window is full a
//! push never allocates. Storage for absolute configurations grows the same way from
//! the first [`SampleWindow::push_absolute`].

use crate::error::{JacobianError, check_vector};

/// One sample, borrowed from the window or from the caller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<'a> {
    /// Gripper increment, length `m`.
    pub dr: &'a [f64],
    /// Tracking-point increment, length `d`.
    pub dc: &'a [f64],
}

/// What a push did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PushOutcome {
    /// Whether the oldest sample was dropped to make room.
    pub evicted: bool,
    /// Number of samples in the window after the push.
    pub len: usize,
    /// Total pushes since the window was created or cleared.
    pub pushes: u64,
}

/// A fixed-capacity FIFO window of samples, stored contiguously.
///
/// ```
/// use dlo_jacobian::SampleWindow;
/// let mut w = SampleWindow::new(2, 3, 2)?;
/// w.push(&[1.0, 0.0], &[0.1, 0.2, 0.3])?;
/// w.push(&[0.0, 1.0], &[0.4, 0.5, 0.6])?;
/// let out = w.push(&[1.0, 1.0], &[0.7, 0.8, 0.9])?;
/// assert!(out.evicted);
/// assert_eq!(w.get(0).unwrap().dr, &[0.0, 1.0]); // the oldest went first
/// # Ok::<(), dlo_jacobian::JacobianError>(())
/// ```
#[derive(Debug, Clone)]
pub struct SampleWindow {
    m: usize,
    d: usize,
    capacity: usize,
    /// Ring of up to `capacity * m` values (grown as the window fills).
    dr: Vec<f64>,
    /// Ring of up to `capacity * d` values (grown as the window fills).
    dc: Vec<f64>,
    /// Slot of the oldest sample.
    head: usize,
    len: usize,
    pushes: u64,
    evictions: u64,
    absolute: Option<Absolute>,
}

/// Absolute configurations that go with each sample, when pushed with
/// [`SampleWindow::push_absolute`].
#[derive(Debug, Clone)]
struct Absolute {
    /// Ring of up to `capacity * m`: the gripper configuration after each sample.
    r: Vec<f64>,
    /// Ring of up to `capacity * d`: the cable configuration after each sample.
    c: Vec<f64>,
    /// Whether slot `i` holds an absolute configuration (as many slots as the
    /// window's storage).
    present: Vec<bool>,
    /// The last configuration seen, the anchor of the next difference.
    last_r: Vec<f64>,
    last_c: Vec<f64>,
    anchored: bool,
}

impl SampleWindow {
    /// A window for `m` gripper DOF and `d` cable coordinates holding at most
    /// `capacity` samples.
    ///
    /// Nothing proportional to `capacity` is allocated here: the storage grows as
    /// samples arrive.
    ///
    /// # Errors
    /// [`JacobianError::InvalidParameter`] if any of the three is zero;
    /// [`JacobianError::TooLarge`] if a full window's size in bytes,
    /// `capacity * (m + d) * 8` (twice that with absolute configurations), would
    /// overflow the address space.
    pub fn new(m: usize, d: usize, capacity: usize) -> Result<Self, JacobianError> {
        for (field, value) in [("m", m), ("d", d), ("capacity", capacity)] {
            if value == 0 {
                return Err(JacobianError::InvalidParameter {
                    field,
                    value: value.to_string(),
                    rule: "must be at least 1",
                });
            }
        }
        // Bytes of a full window with absolute configurations: 2 (m + d) 8 per sample.
        let per_sample = m
            .checked_add(d)
            .and_then(|n| n.checked_mul(16))
            .filter(|&b| b <= isize::MAX as usize);
        let Some(per_sample) = per_sample else {
            return Err(JacobianError::TooLarge {
                field: "d",
                value: d,
                limit: ((isize::MAX as usize) / 16).saturating_sub(m),
                cost: "one sample would not fit in the address space".into(),
            });
        };
        let limit = (isize::MAX as usize) / per_sample;
        if capacity > limit {
            return Err(JacobianError::TooLarge {
                field: "capacity",
                value: capacity,
                limit,
                cost: format!(
                    "a full window of {m} + {d} values per sample would take more than \
                     the address space ({} per sample)",
                    bytes_text(per_sample)
                ),
            });
        }
        Ok(Self {
            m,
            d,
            capacity,
            dr: Vec::new(),
            dc: Vec::new(),
            head: 0,
            len: 0,
            pushes: 0,
            evictions: 0,
            absolute: None,
        })
    }

    /// Gripper DOF `m`.
    pub fn m(&self) -> usize {
        self.m
    }

    /// Cable coordinates `d` (3 per tracking point).
    pub fn d(&self) -> usize {
        self.d
    }

    /// Maximum number of samples (`n_max`).
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Samples held now.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the window holds no sample.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether the next push evicts.
    pub fn is_full(&self) -> bool {
        self.len == self.capacity
    }

    /// Pushes since creation or the last [`clear`](Self::clear).
    pub fn pushes(&self) -> u64 {
        self.pushes
    }

    /// Evictions since creation or the last [`clear`](Self::clear).
    pub fn evictions(&self) -> u64 {
        self.evictions
    }

    /// Checks a sample's lengths and finiteness without pushing it.
    ///
    /// # Errors
    /// [`JacobianError::DimensionMismatch`] or [`JacobianError::NonFinite`].
    pub fn validate(&self, dr: &[f64], dc: &[f64]) -> Result<(), JacobianError> {
        check_vector("dr", dr, self.m)?;
        check_vector("dc", dc, self.d)
    }

    /// Appends a sample, dropping the oldest one if the window is full.
    ///
    /// The sample carries no absolute configuration.
    ///
    /// # Errors
    /// A wrong length or a non-finite entry; the window is then unchanged.
    pub fn push(&mut self, dr: &[f64], dc: &[f64]) -> Result<PushOutcome, JacobianError> {
        self.validate(dr, dc)?;
        self.reserve_next()?;
        Ok(self.push_validated(dr, dc))
    }

    /// Makes room for the next sample: grows the storage (doubling, at most to
    /// `capacity` samples) if the window is not full and its storage is.
    ///
    /// # Errors
    /// [`JacobianError::TooLarge`] if the allocation fails; the window is then
    /// unchanged.
    pub(crate) fn reserve_next(&mut self) -> Result<(), JacobianError> {
        if self.len == self.capacity {
            return Ok(());
        }
        // Not full: nothing was evicted since the last clear, so the head is slot 0
        // and the next sample goes to slot `len`.
        let needed = self.len + 1;
        let stored = (self.dr.len() / self.m).min(self.dc.len() / self.d);
        if needed > stored {
            let samples = needed
                .max(stored.saturating_mul(2))
                .max(16)
                .min(self.capacity);
            let (m, d) = (self.m, self.d);
            grow(&mut self.dr, samples * m, self.capacity)?;
            grow(&mut self.dc, samples * d, self.capacity)?;
        }
        self.sync_absolute()
    }

    /// Grows the absolute configurations' storage to the samples' storage.
    fn sync_absolute(&mut self) -> Result<(), JacobianError> {
        let samples = (self.dr.len() / self.m).min(self.dc.len() / self.d);
        if let Some(abs) = &mut self.absolute
            && abs.present.len() < samples
        {
            grow(&mut abs.r, samples * self.m, self.capacity)?;
            grow(&mut abs.c, samples * self.d, self.capacity)?;
            abs.present
                .try_reserve_exact(samples - abs.present.len())
                .map_err(|_| alloc_failed(samples, self.capacity))?;
            abs.present.resize(samples, false);
        }
        Ok(())
    }

    /// [`push`](Self::push) for a sample the caller has just checked with
    /// [`validate`](Self::validate) (used by [`record`](crate::record), so the push path
    /// scans the sample once).
    pub(crate) fn push_validated(&mut self, dr: &[f64], dc: &[f64]) -> PushOutcome {
        let slot = self.write_slot();
        if let Some(p) = self.absolute.as_mut().and_then(|a| a.present.get_mut(slot)) {
            *p = false;
        }
        self.commit(slot, dr, dc)
    }

    /// Records absolute configurations `r` (length `m`) and `c` (length `d`).
    ///
    /// The first call (or the first after [`clear`](Self::clear) or
    /// [`reanchor`](Self::reanchor)) only sets the anchor and returns `Ok(None)`.
    /// Each later call pushes the sample `(r - r_prev, c - c_prev)` and keeps `(r, c)`
    /// beside it, readable with [`absolute`](Self::absolute).
    ///
    /// # Errors
    /// A wrong length or a non-finite entry; the window is then unchanged.
    pub fn push_absolute(
        &mut self,
        r: &[f64],
        c: &[f64],
    ) -> Result<Option<PushOutcome>, JacobianError> {
        check_vector("r", r, self.m)?;
        check_vector("c", c, self.d)?;
        let (m, d) = (self.m, self.d);
        let abs = self.absolute.get_or_insert_with(|| Absolute {
            r: Vec::new(),
            c: Vec::new(),
            present: Vec::new(),
            last_r: vec![0.0; m],
            last_c: vec![0.0; d],
            anchored: false,
        });
        if !abs.anchored {
            abs.last_r.copy_from_slice(r);
            abs.last_c.copy_from_slice(c);
            abs.anchored = true;
            return Ok(None);
        }
        self.reserve_next()?;
        let slot = self.write_slot();
        let abs = self.absolute.as_mut().expect("allocated above");
        // Differences go straight into the ring slot: no temporary allocation.
        for k in 0..m {
            self.dr[slot * m + k] = r[k] - abs.last_r[k];
        }
        for k in 0..d {
            self.dc[slot * d + k] = c[k] - abs.last_c[k];
        }
        abs.r[slot * m..(slot + 1) * m].copy_from_slice(r);
        abs.c[slot * d..(slot + 1) * d].copy_from_slice(c);
        abs.present[slot] = true;
        abs.last_r.copy_from_slice(r);
        abs.last_c.copy_from_slice(c);
        Ok(Some(self.advance()))
    }

    /// Forgets the anchor of [`push_absolute`](Self::push_absolute), so the next call
    /// starts a new difference chain (e.g. after the plant was reset).
    pub fn reanchor(&mut self) {
        if let Some(abs) = &mut self.absolute {
            abs.anchored = false;
        }
    }

    /// Sample `i`, counted from the oldest (0) to the newest (`len - 1`).
    pub fn get(&self, i: usize) -> Option<Sample<'_>> {
        (i < self.len).then(|| self.sample_at(self.slot_of(i)))
    }

    /// The oldest sample: the one the next push evicts when the window is full.
    pub fn oldest(&self) -> Option<Sample<'_>> {
        self.get(0)
    }

    /// The newest sample.
    pub fn newest(&self) -> Option<Sample<'_>> {
        self.len.checked_sub(1).and_then(|i| self.get(i))
    }

    /// The absolute configurations `(r, c)` after sample `i`, if it was pushed with
    /// [`push_absolute`](Self::push_absolute).
    pub fn absolute(&self, i: usize) -> Option<(&[f64], &[f64])> {
        let abs = self.absolute.as_ref()?;
        if i >= self.len {
            return None;
        }
        let slot = self.slot_of(i);
        abs.present.get(slot).copied().unwrap_or(false).then(|| {
            (
                &abs.r[slot * self.m..(slot + 1) * self.m],
                &abs.c[slot * self.d..(slot + 1) * self.d],
            )
        })
    }

    /// The samples from oldest to newest.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = Sample<'_>> + '_ {
        (0..self.len).map(move |i| self.sample_at(self.slot_of(i)))
    }

    /// The stored samples as (at most) two contiguous row-major blocks, oldest first:
    /// `[(dr_block, dc_block); 2]` where each block holds whole samples. Estimators
    /// use this to stream the window without per-sample bounds checks.
    pub fn as_blocks(&self) -> [(&[f64], &[f64]); 2] {
        let first = (self.capacity - self.head).min(self.len);
        let second = self.len - first;
        let (m, d, h) = (self.m, self.d, self.head);
        [
            (
                &self.dr[h * m..(h + first) * m],
                &self.dc[h * d..(h + first) * d],
            ),
            (&self.dr[..second * m], &self.dc[..second * d]),
        ]
    }

    /// Drops the `count` oldest samples (all of them if `count >= len`), e.g. when
    /// they no longer describe the plant; keeps the storage and the absolute anchor.
    /// They count as evictions. An estimator fed from this window must then be
    /// fitted with [`Estimator::refit_afresh`](crate::Estimator::refit_afresh), so
    /// that no statistic of the dropped samples survives.
    ///
    /// ```
    /// # use dlo_jacobian::SampleWindow;
    /// let mut w = SampleWindow::new(1, 1, 4)?;
    /// for k in 0..4 {
    ///     w.push(&[k as f64], &[0.0])?;
    /// }
    /// w.drop_oldest(3);
    /// assert_eq!(w.len(), 1);
    /// assert_eq!(w.oldest().unwrap().dr, &[3.0]);
    /// # Ok::<(), dlo_jacobian::JacobianError>(())
    /// ```
    pub fn drop_oldest(&mut self, count: usize) {
        let count = count.min(self.len);
        if count == 0 {
            return;
        }
        // The kept samples move to the front of the storage, oldest first, so that a
        // window that is not full always holds its samples in slots `0..len` (a rare
        // O(capacity) move: the adaptive window cuts a few times per goal at most).
        let (m, d, head, len) = (self.m, self.d, self.head, self.len);
        front(&mut self.dr, m, head, count, len);
        front(&mut self.dc, d, head, count, len);
        if let Some(abs) = &mut self.absolute {
            front(&mut abs.r, m, head, count, len);
            front(&mut abs.c, d, head, count, len);
            front(&mut abs.present, 1, head, count, len);
        }
        self.head = 0;
        self.len -= count;
        self.evictions += count as u64;
    }

    /// Drops every sample and the absolute anchor; keeps the storage.
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
        self.pushes = 0;
        self.evictions = 0;
        if let Some(abs) = &mut self.absolute {
            abs.present.iter_mut().for_each(|p| *p = false);
            abs.anchored = false;
        }
    }

    fn slot_of(&self, i: usize) -> usize {
        let s = self.head + i;
        if s >= self.capacity {
            s - self.capacity
        } else {
            s
        }
    }

    fn sample_at(&self, slot: usize) -> Sample<'_> {
        Sample {
            dr: &self.dr[slot * self.m..(slot + 1) * self.m],
            dc: &self.dc[slot * self.d..(slot + 1) * self.d],
        }
    }

    /// The slot the next sample goes to (the oldest one's slot when full).
    fn write_slot(&self) -> usize {
        if self.len == self.capacity {
            self.head
        } else {
            self.slot_of(self.len)
        }
    }

    fn commit(&mut self, slot: usize, dr: &[f64], dc: &[f64]) -> PushOutcome {
        self.dr[slot * self.m..(slot + 1) * self.m].copy_from_slice(dr);
        self.dc[slot * self.d..(slot + 1) * self.d].copy_from_slice(dc);
        self.advance()
    }

    fn advance(&mut self) -> PushOutcome {
        let evicted = self.len == self.capacity;
        if evicted {
            self.head = if self.head + 1 == self.capacity {
                0
            } else {
                self.head + 1
            };
            self.evictions += 1;
        } else {
            self.len += 1;
        }
        self.pushes += 1;
        PushOutcome {
            evicted,
            len: self.len,
            pushes: self.pushes,
        }
    }
}

/// Rotates a ring of `width`-sized slots whose oldest slot is `head` so that it starts
/// at slot 0, then moves slots `count..len` of it to `0..len - count`.
fn front<T: Copy>(ring: &mut [T], width: usize, head: usize, count: usize, len: usize) {
    ring.rotate_left(head * width);
    ring.copy_within(count * width..len * width, 0);
}

/// Grows `v` with zeros to `len` values, reserving fallibly.
fn grow(v: &mut Vec<f64>, len: usize, capacity: usize) -> Result<(), JacobianError> {
    if v.len() < len {
        v.try_reserve_exact(len - v.len())
            .map_err(|_| alloc_failed(len, capacity))?;
        v.resize(len, 0.0);
    }
    Ok(())
}

fn alloc_failed(values: usize, capacity: usize) -> JacobianError {
    JacobianError::TooLarge {
        field: "capacity",
        value: capacity,
        limit: values,
        cost: format!(
            "growing the window's storage to {} failed",
            bytes_text(values.saturating_mul(8))
        ),
    }
}

/// A byte count for messages, e.g. `32.0 GB`.
pub(crate) fn bytes_text(bytes: usize) -> String {
    let b = bytes as f64;
    match b {
        b if b >= 1e9 => format!("{:.1} GB", b / 1e9),
        b if b >= 1e6 => format!("{:.1} MB", b / 1e6),
        b if b >= 1e3 => format!("{:.1} kB", b / 1e3),
        b => format!("{b} bytes"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(k: usize) -> ([f64; 2], [f64; 3]) {
        let x = k as f64;
        ([x, -x], [x, 2.0 * x, 3.0 * x])
    }

    #[test]
    fn rejects_zero_dimensions() {
        for (m, d, c, field) in [(0, 3, 1, "m"), (2, 0, 1, "d"), (2, 3, 0, "capacity")] {
            match SampleWindow::new(m, d, c) {
                Err(JacobianError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
                other => panic!("expected error for {field}, got {other:?}"),
            }
        }
    }

    #[test]
    fn a_huge_capacity_allocates_nothing_until_samples_arrive() {
        // The capacity the planner refused to allocate (32 GB of zeros) before.
        let mut w = SampleWindow::new(4, 255, 1_000_000_000).unwrap();
        assert_eq!(w.dr.capacity() + w.dc.capacity(), 0);
        for k in 0..40 {
            let x = k as f64;
            w.push(&[x; 4], &[x; 255]).unwrap();
        }
        assert!(w.dc.len() <= 64 * 255, "grew by doubling: {}", w.dc.len());
        assert_eq!(w.get(39).unwrap().dc[0], 39.0);
        assert_eq!(w.iter().count(), 40);
    }

    #[test]
    fn sizes_that_overflow_are_errors_not_panics() {
        for (m, d, c) in [
            (4, usize::MAX / 2, 1),
            (4, 255, usize::MAX),
            (usize::MAX, 3, 2),
            (4, 255, 1 << 60),
        ] {
            match SampleWindow::new(m, d, c) {
                Err(JacobianError::TooLarge { field, .. }) => {
                    assert!(field == "d" || field == "capacity")
                }
                other => panic!("({m}, {d}, {c}): expected TooLarge, got {other:?}"),
            }
        }
    }

    #[test]
    fn growing_window_wraps_like_a_preallocated_one() {
        // Capacity 37 is not a power of two: the last growth step stops at 37.
        let mut w = SampleWindow::new(2, 3, 37).unwrap();
        for k in 0..101 {
            let (dr, dc) = sample(k);
            if k % 3 == 0 {
                w.push_absolute(&dr, &dc).unwrap();
            } else {
                w.push(&dr, &dc).unwrap();
            }
        }
        assert_eq!(w.dr.len(), 37 * 2);
        assert_eq!(w.len(), 37);
        let blocks = w.as_blocks();
        let n: usize = blocks.iter().map(|(dr, _)| dr.len() / 2).sum();
        assert_eq!(n, 37);
        assert_eq!(w.newest().unwrap().dc, &[100.0, 200.0, 300.0]);
        // The absolute configurations kept pace with the grown storage.
        assert_eq!(w.absolute(35).unwrap().0, &[99.0, -99.0]);
    }

    #[test]
    fn fifo_eviction_order() {
        let mut w = SampleWindow::new(2, 3, 4).unwrap();
        for k in 0..10 {
            let (dr, dc) = sample(k);
            let out = w.push(&dr, &dc).unwrap();
            assert_eq!(out.evicted, k >= 4);
            assert_eq!(out.len, (k + 1).min(4));
        }
        let seen: Vec<f64> = w.iter().map(|s| s.dr[0]).collect();
        assert_eq!(seen, vec![6.0, 7.0, 8.0, 9.0]);
        assert_eq!(w.oldest().unwrap().dr[0], 6.0);
        assert_eq!(w.newest().unwrap().dc, &[9.0, 18.0, 27.0]);
        assert_eq!(w.evictions(), 6);
        assert_eq!(w.pushes(), 10);
        // The blocks hold the same samples in the same order.
        let blocks = w.as_blocks();
        let from_blocks: Vec<f64> = blocks
            .iter()
            .flat_map(|(dr, _)| dr.chunks(2).map(|c| c[0]))
            .collect();
        assert_eq!(from_blocks, seen);
    }

    #[test]
    fn capacity_one_keeps_only_the_newest() {
        let mut w = SampleWindow::new(2, 3, 1).unwrap();
        for k in 0..5 {
            let (dr, dc) = sample(k);
            w.push(&dr, &dc).unwrap();
            assert_eq!(w.len(), 1);
            assert_eq!(w.get(0).unwrap().dr[0], k as f64);
            assert!(w.get(1).is_none());
        }
    }

    #[test]
    fn partially_filled_window() {
        let mut w = SampleWindow::new(2, 3, 100).unwrap();
        assert!(w.is_empty() && w.oldest().is_none() && w.newest().is_none());
        for k in 0..3 {
            let (dr, dc) = sample(k);
            w.push(&dr, &dc).unwrap();
        }
        assert!(!w.is_full());
        assert_eq!(w.iter().len(), 3);
        let [(a, _), (b, _)] = w.as_blocks();
        assert_eq!((a.len(), b.len()), (6, 0));
    }

    #[test]
    fn bad_samples_leave_the_window_unchanged() {
        let mut w = SampleWindow::new(2, 3, 2).unwrap();
        w.push(&[1.0, 1.0], &[1.0, 1.0, 1.0]).unwrap();
        assert!(matches!(
            w.push(&[1.0], &[1.0, 1.0, 1.0]),
            Err(JacobianError::DimensionMismatch {
                field: "dr",
                expected: 2,
                got: 1
            })
        ));
        assert!(matches!(
            w.push(&[1.0, 1.0], &[1.0, f64::NAN, 1.0]),
            Err(JacobianError::NonFinite {
                field: "dc",
                index: 1,
                ..
            })
        ));
        assert_eq!(w.len(), 1);
        assert_eq!(w.pushes(), 1);
    }

    #[test]
    fn absolute_configurations_give_differences() {
        let mut w = SampleWindow::new(1, 3, 2).unwrap();
        assert!(w.push_absolute(&[0.0], &[0.0, 0.0, 0.0]).unwrap().is_none());
        w.push_absolute(&[1.0], &[1.0, 2.0, 3.0]).unwrap().unwrap();
        w.push_absolute(&[3.0], &[2.0, 2.0, 2.0]).unwrap().unwrap();
        let s = w.get(1).unwrap();
        assert_eq!(s.dr, &[2.0]);
        assert_eq!(s.dc, &[1.0, 0.0, -1.0]);
        assert_eq!(w.absolute(1).unwrap().1, &[2.0, 2.0, 2.0]);
        // A plain push overwrites a slot with no absolute configuration.
        w.push(&[1.0], &[0.0, 0.0, 0.0]).unwrap();
        assert!(w.absolute(1).is_none());
        assert!(w.absolute(0).is_some());
        w.reanchor();
        assert!(w.push_absolute(&[9.0], &[9.0, 9.0, 9.0]).unwrap().is_none());
        assert_eq!(w.len(), 2);
    }

    #[test]
    fn dropping_the_oldest_keeps_the_order_through_a_wrapped_ring() {
        // Capacity 4, 6 absolute pushes (7 configurations): the ring has wrapped.
        let mut w = SampleWindow::new(2, 3, 4).unwrap();
        for k in 0..7 {
            let (r, c) = sample(k * k);
            w.push_absolute(&r, &c).unwrap();
        }
        let before: Vec<(Vec<f64>, Vec<f64>)> = (0..4)
            .map(|i| {
                let (r, c) = w.absolute(i).unwrap();
                (r.to_vec(), c.to_vec())
            })
            .collect();
        let newest: Vec<f64> = w.newest().unwrap().dc.to_vec();
        w.drop_oldest(3);
        assert_eq!(w.len(), 1);
        assert_eq!(w.evictions(), 2 + 3);
        assert_eq!(w.oldest().unwrap().dc, newest.as_slice());
        assert_eq!(
            w.absolute(0).map(|(r, _)| r.to_vec()),
            Some(before[3].0.clone())
        );
        // It fills again in order, the anchor kept: the next difference is from the
        // last configuration.
        for k in 7..10 {
            let (r, c) = sample(k * k);
            w.push_absolute(&r, &c).unwrap();
        }
        assert_eq!(w.len(), 4);
        let firsts: Vec<f64> = w.iter().map(|s| s.dr[0]).collect();
        assert_eq!(
            firsts,
            vec![36.0 - 25.0, 49.0 - 36.0, 64.0 - 49.0, 81.0 - 64.0]
        );
        w.drop_oldest(10);
        assert!(w.is_empty());
    }
}
