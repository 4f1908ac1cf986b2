//! The vehicle link's clock: a control tick is a lockstep marker (answered so the emulator's
//! time flows) or, in real time, the first timed message at or past the due time, with due
//! times on the grid t_0 + k * period.

use super::*;

impl VehicleLink {
    /// Reads vehicle messages into the view until the next control period is due on the
    /// vehicle's clock (see the module documentation for lockstep and real time).
    pub async fn next_tick(&mut self, period_ms: u64) -> Result<Tick, VehicleLinkError> {
        self.period_ms = period_ms.max(1);
        let wait = self.cfg.tick_timeout;
        let hint = if self.cfg.lockstep {
            "no LOCKSTEP marker: is the vehicle an emulator in lockstep mode?"
        } else {
            "no timed telemetry from the vehicle"
        };
        let result = if self.cfg.lockstep {
            tokio::time::timeout(wait, self.next_lockstep_tick()).await
        } else if self.pacer.is_some() {
            if let Some(seq) = self.unanswered_sync.take() {
                // Ticked again without a command: answer the sync that gave the last tick.
                self.answer_sync(seq)?;
            }
            tokio::time::timeout(wait, self.next_paced_tick()).await
        } else {
            tokio::time::timeout(wait, self.next_realtime_tick()).await
        };
        match result {
            Ok(r) => r,
            Err(_) => Err(VehicleLinkError::NoTick {
                endpoint: self.endpoint.clone(),
                waited_s: wait.as_secs_f64(),
                hint,
            }),
        }
    }

    pub(super) async fn next_lockstep_tick(&mut self) -> Result<Tick, VehicleLinkError> {
        if let Some(m) = self.unanswered.take() {
            // Ticked again without a command: let the emulator go on, servos as they were.
            self.answer(m, self.period_ms)?;
        }
        loop {
            let (header, msg) = self.next_message().await?;
            let from = (header.system_id as u8, header.component_id);
            let marker = if self.view.is_from_vehicle(from) {
                Marker::parse(&msg)
            } else {
                None
            };
            self.absorb(header, msg)?;
            let Some(marker) = marker else { continue };
            let t = self.view.observe_time(marker.time_boot_ms);
            match self.next_due_ms {
                Some(due) if t < due => self.answer(marker, due - t)?,
                _ => {
                    self.unanswered = Some(marker);
                    return self.tick(t);
                }
            }
        }
    }

    pub(super) async fn next_realtime_tick(&mut self) -> Result<Tick, VehicleLinkError> {
        loop {
            let (header, msg) = self.next_message().await?;
            self.absorb(header, msg)?;
            if !self.view.clock().started() {
                continue;
            }
            let t = self.view.time_ms();
            if self.next_due_ms.is_none_or(|due| t >= due) {
                self.drain()?;
                let t = self.view.time_ms();
                return self.tick(t);
            }
        }
    }

    pub(super) fn answer(
        &mut self,
        marker: Marker,
        advance_ms: u64,
    ) -> Result<(), VehicleLinkError> {
        let reply = Marker {
            time_boot_ms: marker.time_boot_ms,
            value: (advance_ms as f64 / 1000.0) as f32,
        };
        self.send(reply.message())
    }

    pub(super) fn tick(&mut self, t: u64) -> Result<Tick, VehicleLinkError> {
        let period = self.period_ms;
        let mut next = self.next_due_ms.unwrap_or(t) + period;
        if next <= t {
            next += ((t - next) / period + 1) * period;
        }
        self.next_due_ms = Some(next);
        self.refresh_streams(t)?;
        let home_known = self
            .view
            .home_point()
            .is_some_and(|h| h.source == view::HomeSource::HomePosition);
        if !home_known && self.home_requests < HOME_ATTEMPTS && t >= self.next_home_request_ms {
            self.request_home()?;
        }
        self.ticks += 1;
        Ok(Tick {
            time_ms: t,
            view: self.view.clone(),
            lockstep: self.cfg.lockstep,
            forward: std::mem::take(&mut self.forward),
            notices: std::mem::take(&mut self.notices),
            inbox: std::mem::take(&mut self.inbox),
        })
    }
}
