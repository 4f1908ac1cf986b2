//! A rate limit on repeated STATUSTEXTs: the same text again within a window is dropped, so a
//! decision that flips back and forth (guidance near a threshold, a flaky sensor) cannot fill
//! a ground station's message list. A different text always goes out. Time is the caller's
//! (vehicle time, so the limit holds under lockstep and speed-up).

/// How long an identical text stays suppressed after it was sent, s.
pub const REPEAT_WINDOW_S: f64 = 10.0;

/// Texts sent lately, with when.
#[derive(Debug, Clone, Default)]
pub struct RepeatLimit {
    sent: Vec<(String, f64)>,
}

impl RepeatLimit {
    /// Whether `text` may go out at `now` (s); if so it counts as sent then.
    pub fn allow(&mut self, text: &str, now: f64) -> bool {
        // Forget what is out of the window, so the list stays as short as the texts of 10 s.
        self.sent.retain(|(_, at)| now - at < REPEAT_WINDOW_S);
        if self.sent.iter().any(|(t, _)| t == text) {
            return false;
        }
        self.sent.push((text.to_string(), now));
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeat_within_the_window_is_dropped_and_other_texts_pass() {
        let mut limit = RepeatLimit::default();
        let beat = "Beating upwind on starboard tack";
        // Five times in 20 s, as the issue saw it: the first and the one 10 s later go out.
        let passed: Vec<f64> = [0.0, 4.0, 8.0, 12.0, 16.0]
            .into_iter()
            .filter(|&t| limit.allow(beat, t))
            .collect();
        assert_eq!(passed, vec![0.0, 12.0]);
        assert!(
            limit.allow("Tacking to port", 12.5),
            "another text is not held back"
        );
        assert!(!limit.allow("Tacking to port", 13.0));
        assert!(limit.allow(beat, 22.0));
    }
}
