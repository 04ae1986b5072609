//! Where a flight's words and numbers go: the operator's progress lines, the run folder
//! (events.log, telemetry.csv, summary.json, recording.rrd) and, in real time, the ground
//! station. Both
//! flight loops hand their notes, link events and rows to one [`Outputs`], so a line looks
//! the same whichever loop wrote it.

use anyhow::Result;
use mavlink::dialects::common::MavSeverity;

use common::mission::{Mission, MissionOutput};
use common::supervisor::{Note, NoteSource};

use crate::ground::GroundLink;
use crate::px4_link::LinkEvent;
use crate::recording::{Item, RecordStats, Recorder};
use crate::runlog::{Row, RunLog};
use crate::tape::{Line, Tape, TapeStep};

/// Seconds between two status lines.
const STATUS_EVERY_S: f64 = 2.0;

/// The sinks of one flight.
pub struct Outputs<'a> {
    progress: Box<dyn FnMut(&str) + 'a>,
    log: Option<RunLog>,
    ground: Option<GroundLink>,
    recorder: Option<Recorder>,
    tape: Option<Tape>,
    next_status_s: f64,
}

impl<'a> Outputs<'a> {
    pub fn new(progress: impl FnMut(&str) + 'a, log: Option<RunLog>, ground: Option<GroundLink>) -> Outputs<'a> {
        Outputs { progress: Box::new(progress), log, ground, recorder: None, tape: None, next_status_s: 0.0 }
    }

    /// Records the flight for the Rerun viewer too (see [`crate::recording`]).
    pub fn with_recorder(mut self, recorder: Option<Recorder>) -> Self {
        self.recorder = recorder;
        self
    }

    /// Writes the replay tape too (`--record-frames`; see [`crate::tape`]).
    pub fn with_tape(mut self, tape: Option<Tape>) -> Self {
        self.tape = tape;
        self
    }

    /// Whether a replay tape is written.
    pub fn is_taping(&self) -> bool {
        self.tape.is_some()
    }

    /// A line for the replay tape, if there is one (never waits).
    pub fn tape(&mut self, line: Line) {
        if let Some(t) = self.tape.as_mut() {
            t.line(line);
        }
    }

    /// A control step for the replay tape, if there is one (never waits).
    pub fn tape_step(&mut self, step: TapeStep<'_>) {
        if let Some(t) = self.tape.as_mut() {
            step.write(t);
        }
    }

    /// Closes the replay tape and notes what it holds.
    pub fn finish_tape(&mut self, t: f64) -> Result<()> {
        let Some(tape) = self.tape.take() else { return Ok(()) };
        let text = match tape.finish() {
            Ok(s) => format!(
                "replay tape: {} lines, {} frames, {} depth maps, {:.1} MB; {} frames and {} lines dropped while the disk was behind",
                s.lines,
                s.images,
                s.depth_maps,
                s.bytes as f64 / 1e6,
                s.images_dropped,
                s.lines_dropped
            ),
            Err(e) => format!("replay tape: cut short: {e:#}"),
        };
        self.event(t, &text)
    }

    /// Whether the recording takes a camera image captured at `t` (its image rate).
    pub fn wants_image(&self, t: f64) -> bool {
        self.recorder.as_ref().is_some_and(|r| r.wants_image(t))
    }

    /// Whether there is a recording.
    pub fn is_recording(&self) -> bool {
        self.recorder.is_some()
    }

    /// An item for the recording, if there is one (never waits).
    pub fn record(&mut self, item: Item) {
        if let Some(r) = self.recorder.as_mut() {
            r.send(item);
        }
    }

    /// Closes the recording and notes what it holds.
    pub fn finish_recording(&mut self, t: f64) -> Result<Option<RecordStats>> {
        let Some(r) = self.recorder.take() else { return Ok(None) };
        let stats = r.finish()?;
        self.event(
            t,
            &format!(
                "recording: {} camera images, {} dropped while the recorder was behind, {} other items dropped",
                stats.images_recorded, stats.images_dropped, stats.items_dropped
            ),
        )?;
        Ok(Some(stats))
    }

    pub fn ground(&self) -> Option<&GroundLink> {
        self.ground.as_ref()
    }

    pub fn ground_mut(&mut self) -> Option<&mut GroundLink> {
        self.ground.as_mut()
    }

    pub fn take_ground(&mut self) -> Option<GroundLink> {
        self.ground.take()
    }

    pub fn log_mut(&mut self) -> Option<&mut RunLog> {
        self.log.as_mut()
    }

    /// A line to the operator only.
    pub fn say(&mut self, line: &str) {
        (self.progress)(line);
    }

    /// A timed line to the operator and the event log.
    pub fn event(&mut self, t: f64, text: &str) -> Result<()> {
        (self.progress)(&format!("[{t:7.2} s] {text}"));
        self.record(Item::Event { t, text: text.to_string() });
        if let Some(l) = self.log.as_mut() {
            l.event(t, text)?;
        }
        Ok(())
    }

    /// The supervisor's and the mission's notes, to every sink.
    pub fn notes(&mut self, notes: Vec<Note>) -> Result<()> {
        for n in notes {
            self.event(n.time_s, &n.text)?;
            if let Some(g) = &self.ground {
                let severity = match n.source {
                    NoteSource::Mission => MavSeverity::MAV_SEVERITY_INFO,
                    NoteSource::Supervisor if n.text.starts_with("failsafe") => MavSeverity::MAV_SEVERITY_CRITICAL,
                    NoteSource::Supervisor => MavSeverity::MAV_SEVERITY_NOTICE,
                };
                g.text(severity, &n.text);
            }
        }
        Ok(())
    }

    /// What the PX4 link reported: PX4's own texts go to the ground station too.
    pub fn link_events(&mut self, t: f64, events: Vec<LinkEvent>) -> Result<()> {
        for ev in events {
            match &ev {
                LinkEvent::StatusText(text) => {
                    (self.progress)(&format!("[{t:7.2} s] PX4: {text}"));
                    if let Some(g) = &self.ground {
                        g.text(MavSeverity::MAV_SEVERITY_INFO, &format!("PX4: {text}"));
                    }
                }
                other => (self.progress)(&format!("[{t:7.2} s] link: {other:?}")),
            }
            let line = format!("link: {ev:?}");
            if let Some(l) = self.log.as_mut() {
                l.event(t, &line)?;
            }
            self.record(Item::Event { t, text: line });
        }
        Ok(())
    }

    /// A telemetry row, and every two seconds a status line.
    pub fn row(&mut self, row: &Row, mission: &Mission, output: &MissionOutput) -> Result<()> {
        if let Some(l) = self.log.as_mut() {
            l.row(row)?;
        }
        if row.time_s >= self.next_status_s {
            self.next_status_s = row.time_s + STATUS_EVERY_S;
            (self.progress)(&crate::control::status_line(row.time_s, mission, output));
        }
        Ok(())
    }

    /// Writes the summary into the run folder.
    pub fn summary(&mut self, json: &str) -> Result<()> {
        match self.log.as_mut() {
            Some(l) => l.write_summary(json),
            None => Ok(()),
        }
    }
}
