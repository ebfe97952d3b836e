//! Real-time speed control: whether the next step is due under the pace asked for
//! (simulated seconds per wall-clock second), and the measured rates that state messages
//! report (steps/s and simulated seconds per wall-clock second).

use std::time::{Duration, Instant};

/// The pace: `None` steps as fast as possible.
#[derive(Debug)]
pub(crate) struct Pace {
    speed: Option<f64>,
    /// The wall-clock instant and simulated time the pace is measured from.
    anchor: Option<(Instant, f64)>,
}

impl Pace {
    /// A pace of `speed` (checked by the caller: `controls::check_speed`).
    pub fn new(speed: Option<f64>) -> Self {
        Self {
            speed,
            anchor: None,
        }
    }

    /// The pace asked for.
    pub fn speed(&self) -> Option<f64> {
        self.speed
    }

    /// A new pace, measured from the next step on.
    pub fn set_speed(&mut self, speed: Option<f64>) {
        self.speed = speed;
        self.restart();
    }

    /// Measures the pace from the next step on (after a pause or a rebuild).
    pub fn restart(&mut self) {
        self.anchor = None;
    }

    /// Whether the next step, from simulated time `t`, is due at `now` (always, unpaced).
    /// Returns the time to wait otherwise. A simulation that falls more than 0.1 s (wall
    /// clock) behind its pace starts again from now instead of catching up in a burst.
    pub fn due(&mut self, now: Instant, t: f64) -> Result<(), Duration> {
        let Some(speed) = self.speed else {
            return Ok(());
        };
        let (wall, sim) = *self.anchor.get_or_insert((now, t));
        let target = sim + (now - wall).as_secs_f64() * speed;
        if t > target {
            // (Capped by the caller; `try_` so that no pace can make it panic.)
            let wait = Duration::try_from_secs_f64((t - target) / speed);
            return Err(wait.unwrap_or(Duration::MAX));
        }
        if (target - t) / speed > 0.1 {
            self.anchor = Some((now, t));
        }
        Ok(())
    }
}

/// Steps/s and simulated seconds per wall-clock second, over about half a second.
#[derive(Debug)]
pub(crate) struct Rates {
    clock: Instant,
    steps: u64,
    time: f64,
    /// Steps per wall-clock second.
    pub steps_per_second: f64,
    /// Simulated seconds per wall-clock second.
    pub sim_rate: f64,
}

impl Rates {
    /// Rates measured from `step` and simulated time `time` on.
    pub fn new(step: u64, time: f64) -> Self {
        Self {
            clock: Instant::now(),
            steps: step,
            time,
            steps_per_second: 0.0,
            sim_rate: 0.0,
        }
    }

    /// Measures from `step` and `time` on (after a rebuild); keeps the last figures.
    pub fn restart(&mut self, step: u64, time: f64) {
        self.clock = Instant::now();
        self.steps = step;
        self.time = time;
    }

    /// Updates the figures about twice a second, given the current step and time.
    pub fn update(&mut self, step: u64, time: f64) {
        let elapsed = self.clock.elapsed().as_secs_f64();
        if elapsed >= 0.5 {
            self.steps_per_second = step.saturating_sub(self.steps) as f64 / elapsed;
            self.sim_rate = (time - self.time).max(0.0) / elapsed;
            self.restart(step, time);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unpaced_every_step_is_due() {
        let mut pace = Pace::new(None);
        assert_eq!(pace.due(Instant::now(), 1e9), Ok(()));
    }

    #[test]
    fn a_pace_waits_until_the_wall_clock_catches_up() {
        let start = Instant::now();
        let mut pace = Pace::new(Some(0.5));
        // The first step is due at once; it anchors the pace at t = 0.
        assert_eq!(pace.due(start, 0.0), Ok(()));
        // At t = 0.01 s simulated, half speed: due 20 ms after the start.
        let wait = pace.due(start, 0.01).unwrap_err();
        assert!((wait.as_secs_f64() - 0.02).abs() < 1e-9, "{wait:?}");
        let later = start + Duration::from_millis(20);
        assert_eq!(pace.due(later, 0.01), Ok(()));
        assert_eq!(pace.speed(), Some(0.5));
    }

    #[test]
    fn a_pace_that_falls_behind_does_not_catch_up_in_a_burst() {
        let start = Instant::now();
        let mut pace = Pace::new(Some(1.0));
        assert_eq!(pace.due(start, 0.0), Ok(()));
        // One second later only 0.1 s was simulated (a slow machine): the pace restarts
        // from there, so 0.11 s is due 10 ms later, not at once.
        let late = start + Duration::from_secs(1);
        assert_eq!(pace.due(late, 0.1), Ok(()));
        let wait = pace.due(late, 0.11).unwrap_err();
        assert!((wait.as_secs_f64() - 0.01).abs() < 1e-9, "{wait:?}");
        // A new speed (or a restart) measures from the next step.
        pace.set_speed(Some(2.0));
        assert_eq!(pace.due(late, 0.11), Ok(()));
    }

    #[test]
    fn rates_are_measured_over_half_a_second() {
        let mut rates = Rates::new(10, 1.0);
        rates.update(20, 2.0);
        assert_eq!(rates.steps_per_second, 0.0, "too early");
        rates.clock = rates.clock.checked_sub(Duration::from_secs(1)).unwrap();
        rates.update(110, 1.5);
        assert!((rates.steps_per_second - 100.0).abs() < 1.0);
        assert!((rates.sim_rate - 0.5).abs() < 0.01);
    }
}
