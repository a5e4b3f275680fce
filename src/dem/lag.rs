//! The cruising block's owed moves.
//!
//! Every step moves each grain of the cruising block by the same `dx`
//! ([`crate::dem::neighbor`]). The moves are owed, not made, and made later
//! as the same additions in the same order, so the bits are those of moving
//! every step. A rebuild reads only the block's front (where the jet meets
//! the pile) and its rear's box, which moves with the block; it brings the
//! entries it reads up to date ([`Lag::catch_up_from`]), and the rear keeps
//! owing. The rest is made at the end of each run of steps
//! ([`Lag::catch_up`]), before anything else reads the positions.

use crate::math::V2;

/// Moves owed by the block's entries: `0..front` owe `count + extra` times
/// `dx`, `front..` owe `count` times. `extra == 0` implies `front == 0`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Lag {
    dx: V2,
    count: u32,
    front: usize,
    extra: u32,
}

impl Lag {
    /// Owe one more move `dx` of every entry. The caller makes the owed
    /// moves first ([`Lag::catch_up`]) when [`Lag::takes`] refuses `dx`.
    pub fn push(&mut self, dx: V2) {
        debug_assert!(self.takes(dx));
        self.dx = dx;
        self.count += 1;
    }

    /// Whether [`Lag::push`] may add `dx`: nothing is owed, or the owed
    /// moves are `dx` bit for bit and one more does not overflow.
    pub fn takes(&self, dx: V2) -> bool {
        let bits = |v: V2| (v.x.to_bits(), v.y.to_bits());
        let owed = self.count.saturating_add(self.extra);
        owed == 0 || (bits(self.dx) == bits(dx) && owed < u32::MAX)
    }

    /// Make every owed move of `block` (the positions of the block's entries).
    pub fn catch_up(&mut self, block: &mut [V2], threads: usize) {
        let Lag {
            dx,
            count,
            front,
            extra,
        } = std::mem::take(self);
        debug_assert!(
            front <= block.len(),
            "the block lost an entry that owed moves"
        );
        let (rear, rest) = block.split_at_mut(front);
        owe(rear, dx, count + extra, threads);
        owe(rest, dx, count, threads);
    }

    /// Make the owed moves of the entries `from..` of `block` (and perhaps
    /// of some before): the rear keeps owing.
    pub fn catch_up_from(&mut self, block: &mut [V2], from: usize, threads: usize) {
        let from = from.min(block.len());
        // Entries `f..mid` owe `count + extra`, `mid..` owe `count`.
        let f = if self.extra == 0 {
            from
        } else {
            from.min(self.front)
        };
        let mid = self.front.max(f);
        debug_assert!(
            mid <= block.len(),
            "the block lost an entry that owed moves"
        );
        let (dx, count) = (self.dx, self.count);
        owe(&mut block[f..mid], dx, count + self.extra, threads);
        owe(&mut block[mid..], dx, count, threads);
        self.count = 0;
        let extra = self.extra + count;
        (self.front, self.extra) = if f == 0 || extra == 0 {
            (0, 0)
        } else {
            (f, extra)
        };
    }

    /// The first entry whose position is current: `front` after a
    /// [`Lag::catch_up_from`], 0 when nothing is owed, `None` while every
    /// entry owes.
    pub fn current_from(&self) -> Option<usize> {
        match (self.count, self.extra) {
            (0, 0) => Some(0),
            (0, _) => Some(self.front),
            _ => None,
        }
    }

    /// The position entry `k` of `block` has once its owed moves are made.
    pub fn position(&self, block: &[V2], k: usize) -> V2 {
        let owed = if k < self.front {
            self.count + self.extra
        } else {
            self.count
        };
        let mut p = block[k];
        for _ in 0..owed {
            p += self.dx;
        }
        p
    }
}

/// `count` times `p += dx` for every `p` of `block`, on the current rayon
/// pool's threads with `threads > 1` (each grain's additions are its own).
fn owe(block: &mut [V2], dx: V2, count: u32, threads: usize) {
    if count == 0 {
        return;
    }
    if threads > 1 {
        use rayon::prelude::*;
        block
            .par_chunks_mut(1 << 14)
            .for_each(|c| owe_serial(c, dx, count));
    } else {
        owe_serial(block, dx, count);
    }
}

/// [`owe`] on this thread. Thirty-two grains at a time, then eight, then
/// one: each addition waits for the one before it on the same grain, so a
/// run of grains keeps that many chains in flight (with AVX-512, eight
/// registers of four grains, which covers the adder's latency), and the
/// positions are read and written once.
fn owe_serial(block: &mut [V2], dx: V2, count: u32) {
    let mut wide = block.chunks_exact_mut(32);
    for c in &mut wide {
        owe_run::<32>(c, dx, count);
    }
    let mut narrow = wide.into_remainder().chunks_exact_mut(8);
    for c in &mut narrow {
        owe_run::<8>(c, dx, count);
    }
    for p in narrow.into_remainder() {
        for _ in 0..count {
            *p += dx;
        }
    }
}

/// [`owe_serial`] on a run of exactly `N` grains, held in registers.
fn owe_run<const N: usize>(run: &mut [V2], dx: V2, count: u32) {
    let mut q: [V2; N] = (*run).try_into().unwrap();
    for _ in 0..count {
        for p in &mut q {
            *p += dx;
        }
    }
    run.copy_from_slice(&q);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every entry of `block` moved `moves[k]` times by `dx`, one addition at a time.
    fn moved(block: &[V2], dx: V2, moves: &[u32]) -> Vec<V2> {
        block
            .iter()
            .zip(moves)
            .map(|(&p, &m)| (0..m).fold(p, |p, _| p + dx))
            .collect()
    }

    #[test]
    fn partial_catch_ups_give_the_bits_of_moving_every_step() {
        let dx = V2::new(0.1, -1.0 / 3.0);
        let start: Vec<V2> = (0..77)
            .map(|k| V2::new(k as f64 * 0.37 + 1e3, 1.0 / (k as f64 + 1.0)))
            .collect();
        let mut block = start.clone();
        let mut lag = Lag::default();
        let mut moves = vec![0u32; block.len()];
        // Steps, partial catch-ups from entries that move back, and reads
        // of single entries between them.
        for (steps, from) in [(5, 60), (3, 70), (4, 40), (2, 41), (6, 0), (3, 76), (1, 77)] {
            for _ in 0..steps {
                assert!(lag.takes(dx));
                lag.push(dx);
                moves.iter_mut().for_each(|m| *m += 1);
            }
            assert_eq!(lag.current_from(), None);
            let want = moved(&start, dx, &moves);
            for k in [0, 39, 40, 59, 60, 76] {
                assert_eq!(lag.position(&block, k), want[k], "entry {k}");
            }
            lag.catch_up_from(&mut block, from, 1);
            let c = lag.current_from().expect("caught up from some entry");
            assert!(c <= from, "current from {c}, asked {from}");
            assert_eq!(&block[c..], &want[c..]);
            for (k, &w) in want.iter().enumerate() {
                assert_eq!(lag.position(&block, k), w, "entry {k}");
            }
        }
        assert!(
            !lag.takes(V2::new(0.1, 0.0)),
            "another move while some are owed"
        );
        lag.catch_up(&mut block, 1);
        assert_eq!(lag.current_from(), Some(0));
        assert_eq!(block, moved(&start, dx, &moves));
        assert!(lag.takes(V2::new(0.1, 0.0)), "nothing owed: any move");
        // With nothing owed, a partial catch-up leaves no rear behind, and a
        // block that then shrinks owes nothing.
        lag.catch_up_from(&mut block, 30, 1);
        assert_eq!(lag.current_from(), Some(0));
        lag.catch_up(&mut block[..10], 1);
        assert_eq!(block, moved(&start, dx, &moves));
    }
}
