//! Posing people for a capture that takes time (a LiDAR sweep, a pan scanner's scan, a rolling-shutter
//! frame): the capture is cut into *pose windows*, everyone a window can see is posed once, at the window's
//! pose time, and a pose is kept from one capture to the next while the person's state is unchanged.
//!
//! Why windows: skinning a mesh and refitting its BVH costs far more than the rays that meet it, so people
//! are not posed per ray. A window of at most `2 · max_pose_error` posed at its middle keeps every ray
//! within `max_pose_error` of the pose it sees. Why a cache: a person standing still has the same state
//! (and so the same mesh, bit for bit) in every window, so their posed mesh is shared, not rebuilt. Why a
//! spare pool: a new pose is about a megabyte of buffers; reusing those of a pose nobody holds any more
//! saves the allocator that traffic every capture.

use std::ops::Range;
use std::sync::Arc;

use rayon::prelude::*;

use bodyscan_sim::time::{SimDuration, SimTime};
use bodyscan_sim::world::{PersonState, PosedPerson, World};

/// How a capture interval `[start, end)` is cut into pose windows of equal length (the last one shorter).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowCut {
    start: SimTime,
    end: SimTime,
    length_nanos: SimDuration,
    count: usize,
    frozen: bool,
}

impl WindowCut {
    /// Cuts `[start, end)` (ns) into windows short enough that a ray fired up to `firing_spread_nanos`
    /// after an instant of its window is within `max_pose_error_nanos` of the window's middle: windows of
    /// `2 · max_pose_error − 2 · firing_spread` (at least 1 ns). `frozen` poses every window at `start`
    /// (breaking the bound on purpose: the world at one instant).
    pub fn new(
        start: SimTime,
        end: SimTime,
        max_pose_error_nanos: SimDuration,
        firing_spread_nanos: SimDuration,
        frozen: bool,
    ) -> WindowCut {
        let length_nanos = (max_pose_error_nanos * 2)
            .saturating_sub(firing_spread_nanos * 2)
            .max(SimDuration::from_nanos(1));
        let count = (end - start).div_ceil(length_nanos).max(1) as usize;
        WindowCut {
            start,
            end,
            length_nanos,
            count,
            frozen,
        }
    }

    /// Number of windows (at least 1).
    pub fn count(&self) -> usize {
        self.count
    }

    /// Length of every window but possibly the last, ns.
    pub fn length_nanos(&self) -> SimDuration {
        self.length_nanos
    }

    /// The window holding instant `t_nanos` (ns, not before the start); instants at or past the end fall
    /// in the last window.
    #[inline]
    pub fn window_of(&self, t_nanos: SimTime) -> usize {
        (((t_nanos - self.start) / self.length_nanos) as usize).min(self.count - 1)
    }

    /// When window `w`'s people are posed, ns: its middle, or the start when frozen.
    #[inline]
    pub fn pose_time(&self, w: usize) -> SimTime {
        if self.frozen {
            self.start
        } else {
            let a = self.start + self.length_nanos * w as u64;
            let b = (a + self.length_nanos).min(self.end);
            a + (b - a) / 2
        }
    }

    /// Every person's state at each window's pose time: `states[window][person]`.
    pub fn states(&self, world: &World) -> Vec<Vec<PersonState>> {
        (0..self.count)
            .map(|w| states_at(world, self.pose_time(w)))
            .collect()
    }
}

/// Every person's state at `t_nanos`, in the world's order.
pub fn states_at(world: &World, t_nanos: SimTime) -> Vec<PersonState> {
    world.people.iter().map(|p| p.state_at(t_nanos)).collect()
}

/// The bands of a rolling-shutter image of `rows` rows read out over `readout_nanos`: as few bands of equal
/// row count as keep each band's readout within `2 · max_pose_error_nanos` (row time is linear in the row,
/// so equal rows are equal time). One band for a global shutter; never more bands than rows.
pub fn row_bands(
    rows: usize,
    readout_nanos: SimDuration,
    max_pose_error_nanos: SimDuration,
) -> Vec<Range<usize>> {
    if rows == 0 {
        return Vec::new();
    }
    let window = (max_pose_error_nanos * 2).max(SimDuration::from_nanos(1));
    let count = (readout_nanos.div_ceil(window).max(1) as usize).min(rows);
    let per_band = rows.div_ceil(count);
    (0..count)
        .map(|b| b * per_band..((b + 1) * per_band).min(rows))
        .filter(|r| !r.is_empty())
        .collect()
}

/// One pose wanted: person `person` (index into `World::people`) in `state`, their state at `t_nanos`.
#[derive(Clone, Copy)]
pub struct PoseRequest<'s> {
    /// Index into `World::people`.
    pub person: usize,
    /// The pose time, ns.
    pub t_nanos: SimTime,
    /// The person's state then.
    pub state: &'s PersonState,
}

/// The poses one sensor keeps between captures: each person's latest pose, spare buffers, and whether to
/// keep work at all.
pub struct PoseWindows {
    /// Reuse a person's latest pose while their state is unchanged. Off poses everyone anew; the meshes
    /// are the same either way.
    keep_work: bool,
    /// The latest pose of each person (by pose time), indexed like `World::people`.
    latest: Vec<Option<Arc<PosedPerson>>>,
    /// Poses nobody holds any more, whose buffers the next new poses reuse.
    spares: Vec<PosedPerson>,
}

/// Most spare poses kept (each is about a megabyte).
const MAX_SPARE_POSES: usize = 64;

impl PoseWindows {
    /// An empty cache for a world of `people` people.
    pub fn new(people: usize, keep_work: bool) -> PoseWindows {
        PoseWindows {
            keep_work,
            latest: vec![None; people],
            spares: Vec::new(),
        }
    }

    /// Whether poses are kept between captures.
    pub fn keep_work(&self) -> bool {
        self.keep_work
    }

    /// Turns keeping poses on or off (the meshes are the same either way).
    pub fn set_keep_work(&mut self, keep_work: bool) {
        self.keep_work = keep_work;
    }

    /// The pose kept for `person` if it is for `state`.
    fn kept(&self, person: usize, state: &PersonState) -> Option<&Arc<PosedPerson>> {
        self.latest[person]
            .as_ref()
            .filter(|cached| self.keep_work && cached.state == *state)
    }

    /// Poses every request (in parallel), one pose per request in request order, and how many were built
    /// rather than kept. A request is kept when the person's latest pose *before this call* has its state;
    /// afterwards each person's latest pose is the one with the latest pose time.
    pub fn pose(
        &mut self,
        world: &World,
        requests: &[PoseRequest],
    ) -> (Vec<Arc<PosedPerson>>, u64) {
        let prepared = self.prepare(requests);
        let posed: Vec<Arc<PosedPerson>> = requests
            .par_iter()
            .zip(prepared)
            .map(|(r, prepared)| match prepared {
                Prepared::Kept(kept) => kept,
                Prepared::New(spare) => {
                    // Refitted here, in parallel, rather than by whichever of a capture's tasks first
                    // walks the person while the others wait.
                    let posed = build(world, r, spare);
                    posed.refit();
                    Arc::new(posed)
                }
            })
            .collect();
        let built = self.adopt(&posed);
        (posed, built)
    }

    /// What each request needs, in request order: the kept pose, or a spare pose's buffers (if any) to
    /// build it in with [`build`]. Hand the poses to [`PoseWindows::adopt`] once they are built.
    pub fn prepare(&mut self, requests: &[PoseRequest]) -> Vec<Prepared> {
        requests
            .iter()
            .map(|r| match self.kept(r.person, r.state) {
                Some(kept) => Prepared::Kept(Arc::clone(kept)),
                // The person's own spare if there is one: its tree then needs only new boxes.
                None => Prepared::New(
                    match self.spares.iter().rposition(|s| s.person == r.person) {
                        Some(own) => Some(self.spares.swap_remove(own)),
                        None => self.spares.pop(),
                    },
                ),
            })
            .collect()
    }

    /// Takes the poses of [`PoseWindows::prepare`]'s requests, in request order: each person's latest
    /// pose becomes the one with the latest pose time. Returns how many were built rather than kept.
    pub fn adopt(&mut self, posed: &[Arc<PosedPerson>]) -> u64 {
        let built = posed
            .iter()
            .filter(|pose| {
                !self.latest[pose.person]
                    .as_ref()
                    .is_some_and(|cached| Arc::ptr_eq(cached, pose))
            })
            .count() as u64;
        for pose in posed {
            let newer = self.latest[pose.person]
                .as_ref()
                .is_none_or(|cached| cached.t <= pose.t);
            if newer {
                if let Some(old) = self.latest[pose.person].replace(Arc::clone(pose)) {
                    self.recycle(old);
                }
            }
        }
        built
    }

    /// Hands back a pose no longer needed: if nobody else holds it, its buffers serve the next new pose.
    pub fn recycle(&mut self, pose: Arc<PosedPerson>) {
        if self.spares.len() < MAX_SPARE_POSES {
            if let Ok(p) = Arc::try_unwrap(pose) {
                self.spares.push(p);
            }
        }
    }
}

/// A request as [`PoseWindows::prepare`] found it.
// A capture prepares a few dozen requests and moves each spare on once: a box would only add an
// allocation per pose.
#[allow(clippy::large_enum_variant)]
pub enum Prepared {
    /// The person's kept pose, which has the request's state.
    Kept(Arc<PosedPerson>),
    /// To be built ([`build`]), in a spare pose's buffers when there is one.
    New(Option<PosedPerson>),
}

/// Poses `request`'s person, in the buffers of `spare` if given: the skin, whose BVH is refitted by the
/// first ray that walks it ([`PosedPerson::refit`] does it at once).
pub fn build(world: &World, request: &PoseRequest, spare: Option<PosedPerson>) -> PosedPerson {
    PosedPerson::skinned_reusing(
        request.person,
        &world.people[request.person],
        request.t_nanos,
        request.state.clone(),
        spare,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(nanos: u64) -> SimTime {
        SimTime::from_nanos(nanos)
    }

    fn ns(nanos: u64) -> SimDuration {
        SimDuration::from_nanos(nanos)
    }

    #[test]
    fn windows_cover_the_interval_and_pose_at_their_middle() {
        // 100 ms sweep, 5 ms bound, 50 µs firing spread: windows of 9.9 ms, the last one 1 ms.
        let cut = WindowCut::new(at(0), at(100_000_000), ns(5_000_000), ns(50_000), false);
        assert_eq!(cut.length_nanos(), ns(9_900_000));
        assert_eq!(cut.count(), 11);
        assert_eq!(cut.window_of(at(0)), 0);
        assert_eq!(cut.window_of(at(9_899_999)), 0);
        assert_eq!(cut.window_of(at(9_900_000)), 1);
        assert_eq!(cut.window_of(at(200_000_000)), 10);
        assert_eq!(cut.pose_time(0), at(4_950_000));
        assert_eq!(cut.pose_time(10), at(99_000_000 + 500_000));
        let frozen = WindowCut::new(at(7), at(100_000_000), ns(5_000_000), ns(50_000), true);
        assert_eq!(frozen.pose_time(3), at(7));
        // A bound tighter than the firing spread still makes windows.
        assert_eq!(
            WindowCut::new(at(0), at(10), ns(1), ns(5), false).length_nanos(),
            ns(1)
        );
        assert_eq!(WindowCut::new(at(5), at(5), ns(1), ns(0), false).count(), 1);
    }

    #[test]
    fn row_bands_keep_each_band_within_the_bound() {
        assert_eq!(row_bands(480, ns(0), ns(5_000_000)), vec![0..480]);
        // 30 ms readout, 5 ms bound: 3 bands of 160 rows.
        assert_eq!(
            row_bands(480, ns(30_000_000), ns(5_000_000)),
            vec![0..160, 160..320, 320..480]
        );
        // Never more bands than rows, never an empty band.
        assert_eq!(row_bands(2, ns(30_000_000), ns(1)), vec![0..1, 1..2]);
        assert!(row_bands(0, ns(30_000_000), ns(1)).is_empty());
        assert_eq!(row_bands(10, ns(40), ns(10)).len(), 2);
    }
}
