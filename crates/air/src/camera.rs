//! Camera sources: one trait, several sources, and a worker thread that keeps the newest
//! frame in a latest-value slot, reports stalls and reopens a source that failed.
//!
//! Sources: a V4L2 device, a video file or a GStreamer pipeline through OpenCV's
//! `VideoCapture` (the Jetson's CSI cameras and the RealSense D435i colour stream are the
//! real targets), a folder of images, and the simulator's renderer.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use opencv::core::{Mat, MatTraitConst, MatTraitConstManual};
use opencv::videoio::{VideoCaptureTrait, VideoCaptureTraitConst};
use opencv::{imgcodecs, imgproc, videoio};

use crate::clock::Clock;
use crate::slot::LatestSlot;

/// One camera frame: RGB8, row-major, with its capture time and sequence number.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub sequence: u64,
    /// Capture time on the runtime's clock, seconds.
    pub time_s: f64,
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    /// The luma of `rgb`, when the source drew it (the simulator); see [`Frame::gray`].
    pub luma: Option<Vec<u8>>,
    /// Metric z-depth per pixel, only from the simulator (for its MiDaS-like source).
    pub depth_m: Option<Vec<f32>>,
}

impl Frame {
    /// Luma, as the detector wants it: the source's own, or computed from `rgb`.
    pub fn gray(&self) -> std::borrow::Cow<'_, [u8]> {
        match &self.luma {
            Some(l) => std::borrow::Cow::Borrowed(l),
            None => std::borrow::Cow::Owned(common::camera::rgb_to_luma(&self.rgb)),
        }
    }
}

/// An image as a source delivers it, before the worker stamps it.
#[derive(Debug, Clone, PartialEq)]
pub struct RawImage {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    /// A source with its own clock (the simulator) gives the capture time; others leave it
    /// to the worker, which stamps the frame when it arrives.
    pub time_s: Option<f64>,
    /// The luma of `rgb`, from a source that draws it (the simulator).
    pub luma: Option<Vec<u8>>,
    /// Metric depth, from the simulator only.
    pub depth_m: Option<Vec<f32>>,
}

/// Something that yields frames.
pub trait CameraSource: Send {
    /// A human-readable name for logs ("/dev/video0", "images in captures/").
    fn describe(&self) -> String;
    /// (Re)opens the device.
    fn open(&mut self) -> Result<()>;
    /// Blocks for the next frame; `Ok(None)` at the end of a finite source.
    fn grab(&mut self) -> Result<Option<RawImage>>;
}

/// Converts an OpenCV BGR(A)/grey Mat to RGB8.
pub fn mat_to_rgb(mat: &Mat) -> Result<RawImage> {
    let mut rgb = Mat::default();
    let code = match mat.channels() {
        1 => imgproc::COLOR_GRAY2RGB,
        3 => imgproc::COLOR_BGR2RGB,
        4 => imgproc::COLOR_BGRA2RGB,
        n => bail!("unsupported image with {n} channels"),
    };
    imgproc::cvt_color(mat, &mut rgb, code, 0).context("converting to RGB")?;
    let (w, h) = (rgb.cols() as usize, rgb.rows() as usize);
    let bytes = if rgb.is_continuous() { rgb.data_bytes()?.to_vec() } else { rgb.try_clone()?.data_bytes()?.to_vec() };
    if bytes.len() != w * h * 3 {
        bail!("unexpected image layout ({} bytes for {w}x{h})", bytes.len());
    }
    Ok(RawImage { width: w, height: h, rgb: bytes, time_s: None, luma: None, depth_m: None })
}

/// Reads one image file (PNG, JPEG, ...) as RGB8; the error names the file.
pub fn read_image(path: &Path) -> Result<RawImage> {
    let mat = imgcodecs::imread(path.as_os_str(), imgcodecs::IMREAD_COLOR)
        .with_context(|| format!("cannot read image {}", path.display()))?;
    if mat.empty() {
        bail!("cannot read image {}: missing, unreadable or not an image", path.display());
    }
    mat_to_rgb(&mat).with_context(|| format!("{}", path.display()))
}

/// A V4L2 device, a video file or a GStreamer pipeline, through OpenCV.
pub struct VideoCaptureSource {
    spec: String,
    cap: Option<videoio::VideoCapture>,
}

impl VideoCaptureSource {
    /// `spec`: a device index ("0"), a device path ("/dev/video0"), a video file, or a
    /// GStreamer pipeline (anything containing `!`, ending in `appsink`).
    pub fn new(spec: &str) -> VideoCaptureSource {
        VideoCaptureSource { spec: spec.to_string(), cap: None }
    }
}

impl CameraSource for VideoCaptureSource {
    fn describe(&self) -> String {
        self.spec.clone()
    }

    fn open(&mut self) -> Result<()> {
        let spec = self.spec.as_str();
        let cap = if let Ok(index) = spec.parse::<i32>() {
            videoio::VideoCapture::new(index, videoio::CAP_V4L2)
        } else if spec.contains('!') {
            videoio::VideoCapture::from_file(spec, videoio::CAP_GSTREAMER)
        } else if spec.starts_with("/dev/video") {
            videoio::VideoCapture::from_file(spec, videoio::CAP_V4L2)
        } else {
            videoio::VideoCapture::from_file(spec, videoio::CAP_ANY)
        }
        .with_context(|| format!("cannot open camera {spec}"))?;
        if !cap.is_opened().unwrap_or(false) {
            bail!(
                "cannot open camera {spec}: no such device, file or pipeline (for a device, check `v4l2-ctl --list-devices`)"
            );
        }
        self.cap = Some(cap);
        Ok(())
    }

    fn grab(&mut self) -> Result<Option<RawImage>> {
        let cap = self.cap.as_mut().context("camera not open")?;
        let mut mat = Mat::default();
        let ok = cap.read(&mut mat).with_context(|| format!("reading {}", self.spec))?;
        if !ok || mat.empty() {
            // A file ended, or a device went away: the worker decides which by reopening.
            self.cap = None;
            bail!("{}: no frame (end of file or device disconnected)", self.spec);
        }
        mat_to_rgb(&mat).map(Some)
    }
}

/// Image files of a folder, in name order (png, jpg, jpeg, bmp, pgm, ppm, tif, tiff).
pub struct FolderSource {
    dir: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
}

/// Image files in a folder, sorted by name.
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read folder {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                matches!(
                    e.to_ascii_lowercase().as_str(),
                    "png" | "jpg" | "jpeg" | "bmp" | "pgm" | "ppm" | "tif" | "tiff"
                )
            })
        })
        .collect();
    files.sort();
    Ok(files)
}

impl FolderSource {
    pub fn new(dir: &Path) -> FolderSource {
        FolderSource { dir: dir.to_path_buf(), files: Vec::new(), next: 0 }
    }
}

impl CameraSource for FolderSource {
    fn describe(&self) -> String {
        format!("images in {}", self.dir.display())
    }

    fn open(&mut self) -> Result<()> {
        self.files = list_images(&self.dir)?;
        if self.files.is_empty() {
            bail!("{}: no images (png, jpg, bmp, pgm, ppm, tif)", self.dir.display());
        }
        Ok(())
    }

    fn grab(&mut self) -> Result<Option<RawImage>> {
        let Some(path) = self.files.get(self.next).cloned() else { return Ok(None) };
        self.next += 1;
        read_image(&path).map(Some)
    }
}

/// What the camera worker reports.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraEvent {
    Opened { source: String },
    Failed { source: String, error: String },
    EndOfStream,
}

/// Runs a source on a named thread and keeps its newest frame in a slot.
pub struct CameraWorker {
    pub frames: Arc<LatestSlot<Frame>>,
    events: std::sync::mpsc::Receiver<CameraEvent>,
    stop: Arc<AtomicBool>,
    last_frame_ms: Arc<AtomicU64>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl CameraWorker {
    /// Starts the worker. A failed source is reopened after `reopen_backoff`.
    pub fn spawn(
        mut source: Box<dyn CameraSource>,
        clock: Arc<dyn Clock>,
        reopen_backoff: Duration,
    ) -> Result<CameraWorker> {
        let frames = LatestSlot::new();
        let (tx, events) = std::sync::mpsc::sync_channel(64);
        let stop = Arc::new(AtomicBool::new(false));
        let last_frame_ms = Arc::new(AtomicU64::new(u64::MAX));
        let (f, s, l) = (Arc::clone(&frames), Arc::clone(&stop), Arc::clone(&last_frame_ms));
        let handle = std::thread::Builder::new().name("camera".into()).spawn(move || {
            let mut sequence = 0u64;
            let mut open = false;
            while !s.load(Ordering::Relaxed) {
                if !open {
                    match source.open() {
                        Ok(()) => {
                            open = true;
                            let _ = tx.try_send(CameraEvent::Opened { source: source.describe() });
                        }
                        Err(e) => {
                            let _ =
                                tx.try_send(CameraEvent::Failed { source: source.describe(), error: format!("{e:#}") });
                            std::thread::sleep(reopen_backoff);
                            continue;
                        }
                    }
                }
                match source.grab() {
                    Ok(Some(img)) => {
                        let time_s = img.time_s.unwrap_or_else(|| clock.now_s());
                        l.store((time_s * 1000.0) as u64, Ordering::Relaxed);
                        f.publish(Frame {
                            sequence,
                            time_s,
                            width: img.width,
                            height: img.height,
                            rgb: img.rgb,
                            luma: img.luma,
                            depth_m: img.depth_m,
                        });
                        sequence += 1;
                    }
                    Ok(None) => {
                        let _ = tx.try_send(CameraEvent::EndOfStream);
                        break;
                    }
                    Err(e) => {
                        open = false;
                        let _ = tx.try_send(CameraEvent::Failed { source: source.describe(), error: format!("{e:#}") });
                        std::thread::sleep(reopen_backoff);
                    }
                }
            }
            f.close();
        })?;
        Ok(CameraWorker { frames, events, stop, last_frame_ms, handle: Some(handle) })
    }

    /// Milliseconds since the last frame at `now_s`, or `None` before the first frame.
    pub fn frame_age_ms(&self, now_s: f64) -> Option<f64> {
        let last = self.last_frame_ms.load(Ordering::Relaxed);
        (last != u64::MAX).then(|| (now_s * 1000.0 - last as f64).max(0.0))
    }

    /// True when frames have been missing for longer than `limit_ms` (or never came).
    pub fn stalled(&self, now_s: f64, started_s: f64, limit_ms: f64) -> bool {
        match self.frame_age_ms(now_s) {
            Some(age) => age > limit_ms,
            None => (now_s - started_s) * 1000.0 > limit_ms,
        }
    }

    /// Events since the last call.
    pub fn events(&self) -> Vec<CameraEvent> {
        self.events.try_iter().collect()
    }

    /// Stops the thread (it may finish its current grab first).
    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        self.frames.close();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for CameraWorker {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

    /// A clock the test sets by hand.
    struct ManualClock(AtomicU64);

    impl Clock for ManualClock {
        fn now_s(&self) -> f64 {
            self.0.load(Ordering::Relaxed) as f64 / 1000.0
        }
    }

    enum Feed {
        Frame,
        Fail,
    }

    /// The test's end of a camera: frames and failures arrive on a channel.
    struct FakeCamera {
        feed: Receiver<Feed>,
        opens: Arc<AtomicU64>,
    }

    impl CameraSource for FakeCamera {
        fn describe(&self) -> String {
            "fake".into()
        }
        fn open(&mut self) -> Result<()> {
            self.opens.fetch_add(1, Ordering::Relaxed);
            Ok(())
        }
        fn grab(&mut self) -> Result<Option<RawImage>> {
            match self.feed.recv() {
                Ok(Feed::Frame) => {
                    Ok(Some(RawImage { width: 2, height: 1, rgb: vec![0; 6], time_s: None, luma: None, depth_m: None }))
                }
                Ok(Feed::Fail) => bail!("device unplugged"),
                Err(_) => Ok(None),
            }
        }
    }

    fn start() -> (CameraWorker, SyncSender<Feed>, Arc<ManualClock>, Arc<AtomicU64>) {
        let (tx, rx) = sync_channel(8);
        let clock = Arc::new(ManualClock(AtomicU64::new(1000)));
        let opens = Arc::new(AtomicU64::new(0));
        let src = FakeCamera { feed: rx, opens: Arc::clone(&opens) };
        let w = CameraWorker::spawn(Box::new(src), clock.clone(), Duration::from_millis(1)).expect("spawn");
        (w, tx, clock, opens)
    }

    #[test]
    fn frames_are_stamped_and_stalls_reported() {
        let (mut w, tx, clock, _) = start();
        assert!(w.stalled(1.5, 1.0, 200.0), "no frame for 500 ms since start");
        tx.send(Feed::Frame).expect("feed");
        let (v, f) = w.frames.wait_newer(0, Duration::from_secs(5)).expect("a frame");
        assert_eq!((f.sequence, f.time_s), (0, 1.0));
        clock.0.store(1100, Ordering::Relaxed);
        tx.send(Feed::Frame).expect("feed");
        let (_, f) = w.frames.wait_newer(v, Duration::from_secs(5)).expect("a frame");
        assert_eq!((f.sequence, f.time_s), (1, 1.1));
        assert!(!w.stalled(1.2, 1.0, 200.0));
        assert!(w.stalled(1.35, 1.0, 200.0), "frames missing for 250 ms");
        drop(tx);
        // The worker closes the slot when the source ends; wait for that (bounded).
        let _ = w.frames.wait_newer(u64::MAX, Duration::from_secs(5));
        assert!(w.frames.is_closed());
        w.stop();
        assert!(w.events().contains(&CameraEvent::EndOfStream));
    }

    #[test]
    fn a_failed_source_is_reported_and_reopened() {
        let (mut w, tx, _, opens) = start();
        tx.send(Feed::Fail).expect("feed");
        tx.send(Feed::Frame).expect("feed");
        let (_, f) = w.frames.wait_newer(0, Duration::from_secs(5)).expect("a frame after reopening");
        assert_eq!(f.sequence, 0);
        assert_eq!(opens.load(Ordering::Relaxed), 2, "opened, failed, reopened");
        let ev = w.events();
        assert!(
            ev.iter().any(|e| matches!(e, CameraEvent::Failed { error, .. } if error.contains("unplugged"))),
            "{ev:?}"
        );
        drop(tx);
        w.stop();
    }
}
