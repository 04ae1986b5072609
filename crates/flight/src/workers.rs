//! Named worker threads whose end is always looked at: a thread that panics is reported
//! with its message (and the flight loop raises the failsafe), never swallowed by an
//! ignored `join`.

use std::any::Any;
use std::thread::JoinHandle;

use anyhow::{Context, Result};

/// A named thread and what became of it.
#[derive(Debug)]
pub struct Worker {
    name: String,
    handle: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts `body` on a thread called `name`.
    pub fn spawn(name: &str, body: impl FnOnce() + Send + 'static) -> Result<Worker> {
        let handle = std::thread::Builder::new()
            .name(name.into())
            .spawn(body)
            .with_context(|| format!("cannot start the {name} thread"))?;
        Ok(Worker { name: name.into(), handle: Some(handle) })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// If the thread has ended by a panic, its report (once); `None` while it runs or
    /// after a normal end.
    pub fn failure(&mut self) -> Option<String> {
        if !self.handle.as_ref().is_some_and(JoinHandle::is_finished) {
            return None;
        }
        self.join_now()
    }

    /// Waits for the thread; its panic report, if it panicked.
    pub fn join(mut self) -> Option<String> {
        self.join_now()
    }

    fn join_now(&mut self) -> Option<String> {
        let h = self.handle.take()?;
        h.join().err().map(|payload| format!("thread {} panicked: {}", self.name, panic_message(&*payload)))
    }
}

/// The text a panic was raised with.
pub fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_is_reported_with_its_message() {
        let w = Worker::spawn("test-panics", || panic!("boom at frame 7")).expect("spawn");
        let report = w.join().expect("a report");
        assert!(report.contains("boom at frame 7"), "{report}");
    }

    #[test]
    fn a_normal_end_reports_nothing() {
        let w = Worker::spawn("test-ends", || {}).expect("spawn");
        assert_eq!(w.join(), None);
    }

    #[test]
    fn a_running_thread_has_no_failure_yet() {
        let (tx, rx) = std::sync::mpsc::sync_channel::<()>(1);
        let mut w = Worker::spawn("test-waits", move || {
            let _ = rx.recv();
        })
        .expect("spawn");
        assert_eq!(w.failure(), None);
        drop(tx);
        assert_eq!(w.join(), None);
    }
}
