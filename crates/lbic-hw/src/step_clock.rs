//! When the emulator steps its 100 Hz plant on its 500 Hz exchange ticks (pure; no clock).
//!
//! The emulator serves a plant that advances in whole control periods (10 ms) behind a
//! link that exchanges one telegram per 2 ms. A real arm is continuous: a command acts
//! from the exchange tick after it arrives, and a reply carries the state of that tick, so
//! the delay from a client's command to its effect is under one exchange period whatever
//! the client's phase. A plant stepped on a fixed grid of 5 ticks ([`PlantClock::Free`])
//! is not: the client's 100 Hz step and the grid are two free-running 10 ms clocks, and
//! depending on their phase the client's command `u_k` acts on the plant in the step that
//! the client reads at `k + 1` (the relation of an in-process plant, `y_{k+1} = f(x_k,
//! u_k)`) or one step later. Every late step of the client moves that phase; near the
//! boundary the relation flips between the two from step to step, which an identification
//! sees as a delay of a fraction of a period and as noise (session 9 measured 4.4 ms on
//! two DoFs of one run).
//!
//! [`PlantClock::FollowClient`] (the default) places the plant's steps one exchange tick
//! after each step of the client, so that `u_k` acts in the step that the client reads at
//! `k + 1` with a margin of one exchange period on the command's side and of the rest of
//! the period on the reply's side. A step of the client is seen as a change of the
//! commanded set points at tick `t` after at least `min_gap` ticks without one (a 100 Hz
//! client changes them once per 5 ticks; the driver's ramps change them every tick and are
//! not taken for steps). The rule, at each tick `t`, for `n` ticks per step
//! (`n = exchange_ticks_per_step`, 5), `s` ticks since the last plant step:
//!
//! - an isolated change at `t` makes a step due at `t + 1` (a change still due is then
//!   counted as superseded);
//! - the plant steps if a step is due at or before `t` and `s >= n - 2`, or if
//!   `s >= n` (`s >= n + 1` after a step that followed the client: a command one tick
//!   late is waited for); every step consumes the due change.
//!
//! Over a run the plant makes one step per step of the client; without changes (a held
//! command, ramps) it steps every `n` ticks, as [`PlantClock::Free`] does. With `n < 3`
//! there is no room to follow and both clocks are the fixed grid.

use serde::{Deserialize, Serialize};

/// Which clock steps the emulator's plant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantClock {
    /// Steps one exchange tick after each step of the client (see the module doc).
    #[default]
    FollowClient,
    /// Steps on the ticks that are multiples of `exchange_ticks_per_step`, whatever the
    /// client does (two free-running clocks; the emulator before session 10).
    Free,
}

impl std::str::FromStr for PlantClock {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "follow-client" | "follow_client" => Ok(Self::FollowClient),
            "free" => Ok(Self::Free),
            _ => Err(format!(
                "unknown plant clock '{s}': expected 'follow-client' or 'free'"
            )),
        }
    }
}

/// Counts of a [`StepClock`], for the emulator's report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StepClockStats {
    /// Steps of the client seen (isolated changes of the set points).
    pub client_steps: u64,
    /// Steps of the client replaced by the next one before a plant step used them (each
    /// is a command the plant never acted on).
    pub client_steps_superseded: u64,
    /// Plant steps due to a step of the client.
    pub plant_steps_following: u64,
    /// Plant steps on the fixed spacing (no step of the client due).
    pub plant_steps_spaced: u64,
}

/// The decision rule of the module doc, over exchange-tick indices.
#[derive(Debug, Clone)]
pub struct StepClock {
    clock: PlantClock,
    per_step: u64,
    last_step: Option<u64>,
    last_change: Option<u64>,
    due: Option<u64>,
    last_followed: bool,
    stats: StepClockStats,
}

impl StepClock {
    /// A clock for `per_step` exchange ticks per plant step (at least 1).
    pub fn new(clock: PlantClock, per_step: u32) -> Self {
        let per_step = u64::from(per_step.max(1));
        let clock = if per_step < 3 {
            PlantClock::Free
        } else {
            clock
        };
        Self {
            clock,
            per_step,
            last_step: None,
            last_change: None,
            due: None,
            last_followed: false,
            stats: StepClockStats::default(),
        }
    }

    /// The clock in use (`Free` when `per_step < 3`).
    pub fn clock(&self) -> PlantClock {
        self.clock
    }

    /// What it counted so far.
    pub fn stats(&self) -> StepClockStats {
        self.stats
    }

    /// Exchange tick `tick` (increasing; ticks may be skipped after a stall): `changed`
    /// whether the client's set points differ from those of the previous tick. Returns
    /// whether the plant steps at this tick (with the latest command).
    pub fn tick(&mut self, tick: u64, changed: bool) -> bool {
        let n = self.per_step;
        let min_gap = n.saturating_sub(2).max(1);
        let mut client_step = false;
        if changed {
            client_step = self
                .last_change
                .is_none_or(|c| tick.saturating_sub(c) >= min_gap);
            self.last_change = Some(tick);
            if client_step {
                self.stats.client_steps += 1;
                if self.due.is_some() {
                    self.stats.client_steps_superseded += 1;
                }
                self.due = Some(tick + 1);
            }
        }
        let following = self.due.is_some_and(|d| d <= tick);
        let step = match (self.clock, self.last_step) {
            (PlantClock::Free, _) => tick.is_multiple_of(n),
            (PlantClock::FollowClient, None) => true,
            (PlantClock::FollowClient, Some(last)) => {
                let s = tick.saturating_sub(last);
                let spacing = if self.last_followed { n + 1 } else { n };
                // A client step seen now is followed at the next tick, not on the spacing.
                (following && s >= min_gap) || (s >= spacing && !client_step)
            }
        };
        if step {
            if self.clock == PlantClock::FollowClient && following {
                self.stats.plant_steps_following += 1;
                self.last_followed = true;
            } else {
                self.stats.plant_steps_spaced += 1;
                self.last_followed = false;
            }
            // The step acts with the latest command, which includes every change seen.
            self.due = None;
            self.last_step = Some(tick);
        }
        step
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `clock` over `ticks` ticks with the client's steps at the given ticks; returns
    /// the ticks at which the plant stepped.
    fn run(clock: &mut StepClock, ticks: u64, changes: &[u64]) -> Vec<u64> {
        (0..ticks)
            .filter(|&t| clock.tick(t, changes.contains(&t)))
            .collect()
    }

    /// For each client step at `c`, the number of plant steps in `[c, next c)`: 1 means
    /// the command acted exactly once.
    fn uses(changes: &[u64], steps: &[u64]) -> Vec<usize> {
        changes
            .windows(2)
            .map(|w| steps.iter().filter(|&&s| s >= w[0] && s < w[1]).count())
            .collect()
    }

    #[test]
    fn free_clock_is_the_fixed_grid() {
        let mut c = StepClock::new(PlantClock::Free, 5);
        let changes: Vec<u64> = (0..40).map(|k| 3 + 5 * k).collect();
        let steps = run(&mut c, 200, &changes);
        assert_eq!(steps, (0..40).map(|k| 5 * k).collect::<Vec<_>>());
        assert_eq!(c.stats().client_steps, 40);
    }

    #[test]
    fn follows_a_regular_client_one_tick_after_each_step() {
        for offset in 0..5 {
            let mut c = StepClock::new(PlantClock::FollowClient, 5);
            let changes: Vec<u64> = (0..40).map(|k| 7 + offset + 5 * k).collect();
            let steps = run(&mut c, 210, &changes);
            // From the second client step on, every plant step is one tick after one (the
            // first may wait a tick more: no step is shorter than `n - 2` ticks).
            let after: Vec<u64> = steps.iter().copied().filter(|&s| s > changes[1]).collect();
            let expect: Vec<u64> = changes[1..].iter().map(|c| c + 1).collect();
            assert_eq!(&after[..expect.len()], &expect[..], "offset {offset}");
            assert_eq!(c.stats().client_steps_superseded, 0);
            assert!(
                uses(&changes, &steps).iter().all(|&u| u == 1),
                "offset {offset}"
            );
        }
    }

    #[test]
    fn free_clock_near_the_boundary_supersedes_and_follow_does_not() {
        // A client whose steps arrive just at the free grid's step, jittered by one tick:
        // the free grid sometimes steps twice on one command and skips the next one.
        let jitter = [0i64, 1, 0, -1, 1, 1, 0, -1, 0, 1, -1, 0, 1, 0, 0, -1];
        let changes: Vec<u64> = (0..160u64)
            .map(|k| (10 + 5 * k as i64 + jitter[k as usize % jitter.len()]) as u64)
            .collect();
        let mut free = StepClock::new(PlantClock::Free, 5);
        let s_free = run(&mut free, 820, &changes);
        let mut follow = StepClock::new(PlantClock::FollowClient, 5);
        let s_follow = run(&mut follow, 820, &changes);
        assert!(
            free.stats().client_steps_superseded > 10,
            "{:?}",
            free.stats()
        );
        assert_eq!(
            follow.stats().client_steps_superseded,
            0,
            "{:?}",
            follow.stats()
        );
        assert!(uses(&changes, &s_follow).iter().all(|&u| u == 1));
        assert!(uses(&changes, &s_free).iter().any(|&u| u != 1));
    }

    #[test]
    fn ramps_and_held_commands_step_on_the_spacing_without_drift() {
        // Changes every tick (a ramp), then none (a held command): one step per 5 ticks.
        let ramp: Vec<u64> = (0..100).collect();
        let mut c = StepClock::new(PlantClock::FollowClient, 5);
        let steps = run(&mut c, 1000, &ramp);
        assert!((199..=201).contains(&steps.len()), "{}", steps.len());
        assert!(
            steps
                .windows(2)
                .all(|w| w[1] - w[0] == 5 || w[1] - w[0] == 6)
        );
    }

    #[test]
    fn a_client_on_time_keeps_the_plant_on_the_wall_clock() {
        // 1000 client steps with +-1 tick jitter: as many plant steps, none lost.
        let changes: Vec<u64> = (0..1000u64)
            .map(|k| (20 + 5 * k as i64 + [0, 1, 0, -1, 0][k as usize % 5]) as u64)
            .collect();
        let mut c = StepClock::new(PlantClock::FollowClient, 5);
        let steps = run(&mut c, 20 + 5 * 1000, &changes);
        assert_eq!(c.stats().plant_steps_following, 1000);
        assert_eq!(steps.len() as u64, 1000 + c.stats().plant_steps_spaced);
        assert!(c.stats().plant_steps_spaced <= 5, "{:?}", c.stats());
    }

    #[test]
    fn a_stall_of_the_client_is_bridged_then_followed_again() {
        // Client steps every 5 ticks, then a 100 ms stall (50 ticks), then again.
        let mut changes: Vec<u64> = (0..20).map(|k| 3 + 5 * k).collect();
        changes.extend((0..20).map(|k| 150 + 5 * k));
        let mut c = StepClock::new(PlantClock::FollowClient, 5);
        let steps = run(&mut c, 260, &changes);
        let gap: Vec<u64> = steps
            .iter()
            .copied()
            .filter(|&s| s > 99 && s < 150)
            .collect();
        assert!(gap.windows(2).all(|w| w[1] - w[0] == 5), "{gap:?}");
        assert!(
            changes.iter().all(|c| steps.contains(&(c + 1))),
            "{steps:?}"
        );
        assert!(uses(&changes[20..], &steps).iter().all(|&u| u == 1));
        assert_eq!(c.stats().client_steps_superseded, 0);
    }

    #[test]
    fn short_grids_are_the_fixed_grid() {
        assert_eq!(
            StepClock::new(PlantClock::FollowClient, 2).clock(),
            PlantClock::Free
        );
        assert_eq!("free".parse::<PlantClock>(), Ok(PlantClock::Free));
        assert!(
            "x".parse::<PlantClock>()
                .unwrap_err()
                .contains("follow-client")
        );
    }
}
