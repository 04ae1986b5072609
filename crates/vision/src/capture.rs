//! Frame sources through OpenCV (feature `opencv`): a V4L2 device, a video file or a
//! GStreamer pipeline through `VideoCapture` (the Jetson's CSI cameras and the RealSense
//! D435i colour stream are the real targets), and a folder of images.

use std::path::{Path, PathBuf};

use opencv::core::{Mat, MatTraitConst, MatTraitConstManual, VectorToVec};
use opencv::videoio::{VideoCaptureTrait, VideoCaptureTraitConst};
use opencv::{imgcodecs, imgproc, videoio};

use crate::camera::{CameraSource, RawImage, list_images};
use crate::error::{Error, Result};

/// Converts an OpenCV BGR(A)/grey Mat to RGB8.
pub fn mat_to_rgb(mat: &Mat) -> Result<RawImage> {
    let mut rgb = Mat::default();
    let code = match mat.channels() {
        1 => imgproc::COLOR_GRAY2RGB,
        3 => imgproc::COLOR_BGR2RGB,
        4 => imgproc::COLOR_BGRA2RGB,
        n => {
            return Err(Error::Camera {
                camera: "image".into(),
                reason: format!("unsupported image with {n} channels"),
            });
        }
    };
    imgproc::cvt_color(mat, &mut rgb, code, 0).map_err(Error::opencv("converting to RGB"))?;
    let (w, h) = (rgb.cols() as usize, rgb.rows() as usize);
    let bytes = if rgb.is_continuous() {
        rgb.data_bytes().map_err(Error::opencv("reading pixels"))?.to_vec()
    } else {
        rgb.try_clone().and_then(|m| m.data_bytes().map(<[u8]>::to_vec)).map_err(Error::opencv("reading pixels"))?
    };
    if bytes.len() != w * h * 3 {
        return Err(Error::Camera {
            camera: "image".into(),
            reason: format!("unexpected image layout ({} bytes for {w}x{h})", bytes.len()),
        });
    }
    Ok(RawImage { width: w, height: h, rgb: bytes, time_s: None, luma: None, depth_m: None })
}

/// Encodes an RGB8 image (`w` x `h`, row-major) as JPEG at `quality` (1-100), through
/// OpenCV's encoder.
pub fn encode_jpeg(rgb: &[u8], w: usize, h: usize, quality: u8) -> Result<Vec<u8>> {
    if rgb.len() != w * h * 3 || w == 0 || h == 0 {
        return Err(Error::Camera {
            camera: "jpeg".into(),
            reason: format!("{} bytes is not a {w}x{h} RGB image", rgb.len()),
        });
    }
    let flat = Mat::from_slice(rgb).map_err(Error::opencv("wrapping an image"))?;
    let rgb_mat = flat.reshape(3, h as i32).map_err(Error::opencv("shaping an image"))?;
    let mut bgr = Mat::default();
    imgproc::cvt_color(&rgb_mat, &mut bgr, imgproc::COLOR_RGB2BGR, 0).map_err(Error::opencv("converting to BGR"))?;
    let mut out = opencv::core::Vector::<u8>::new();
    let params =
        opencv::core::Vector::<i32>::from_slice(&[imgcodecs::IMWRITE_JPEG_QUALITY, i32::from(quality.clamp(1, 100))]);
    imgcodecs::imencode(".jpg", &bgr, &mut out, &params).map_err(Error::opencv("encoding a JPEG"))?;
    Ok(out.to_vec())
}

/// Encodes a one-channel image (`w` x `h`, row-major, 8 or 16 bits) as PNG, through
/// OpenCV's encoder.
pub fn encode_png_gray8(pixels: &[u8], w: usize, h: usize) -> Result<Vec<u8>> {
    encode_png_gray(pixels, w, h)
}

/// [`encode_png_gray8`] for 16-bit pixels.
pub fn encode_png_gray16(pixels: &[u16], w: usize, h: usize) -> Result<Vec<u8>> {
    encode_png_gray(pixels, w, h)
}

fn encode_png_gray<T: opencv::core::DataType>(pixels: &[T], w: usize, h: usize) -> Result<Vec<u8>> {
    if pixels.len() != w * h || w == 0 || h == 0 {
        return Err(Error::Camera {
            camera: "png".into(),
            reason: format!("{} pixels is not a {w}x{h} image", pixels.len()),
        });
    }
    let flat = Mat::from_slice(pixels).map_err(Error::opencv("wrapping an image"))?;
    let mat = flat.reshape(1, h as i32).map_err(Error::opencv("shaping an image"))?;
    let mut out = opencv::core::Vector::<u8>::new();
    imgcodecs::imencode(".png", &mat, &mut out, &opencv::core::Vector::new())
        .map_err(Error::opencv("encoding a PNG"))?;
    Ok(out.to_vec())
}

/// Reads one image file (PNG, JPEG, ...) as RGB8; the error names the file.
pub fn read_image(path: &Path) -> Result<RawImage> {
    let mat = imgcodecs::imread(path.as_os_str(), imgcodecs::IMREAD_COLOR)
        .map_err(Error::opencv(format!("reading image {}", path.display())))?;
    if mat.empty() {
        return Err(Error::bad_file(path, "missing, unreadable or not an image"));
    }
    mat_to_rgb(&mat).map_err(|e| Error::bad_file(path, e.to_string()))
}

/// Reads an 8-bit one-channel image file (a grey PNG) exactly as stored: (pixels,
/// width, height); the error names the file.
pub fn read_gray8(path: &Path) -> Result<(Vec<u8>, usize, usize)> {
    let mat = imgcodecs::imread(path.as_os_str(), imgcodecs::IMREAD_UNCHANGED)
        .map_err(Error::opencv(format!("reading image {}", path.display())))?;
    if mat.empty() {
        return Err(Error::bad_file(path, "missing, unreadable or not an image"));
    }
    if mat.typ() != opencv::core::CV_8UC1 {
        return Err(Error::bad_file(path, "not an 8-bit grey image"));
    }
    let (w, h) = (mat.cols() as usize, mat.rows() as usize);
    let bytes = mat.data_bytes().map_err(Error::opencv("reading pixels"))?.to_vec();
    Ok((bytes, w, h))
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
        .map_err(Error::opencv(format!("opening camera {spec}")))?;
        if !cap.is_opened().unwrap_or(false) {
            return Err(Error::Camera {
                camera: spec.into(),
                reason: "no such device, file or pipeline (for a device, check `v4l2-ctl --list-devices`)".into(),
            });
        }
        self.cap = Some(cap);
        Ok(())
    }

    fn grab(&mut self) -> Result<Option<RawImage>> {
        let cap =
            self.cap.as_mut().ok_or_else(|| Error::Camera { camera: self.spec.clone(), reason: "not open".into() })?;
        let mut mat = Mat::default();
        let ok = cap.read(&mut mat).map_err(Error::opencv(format!("reading {}", self.spec)))?;
        if !ok || mat.empty() {
            // A file ended, or a device went away: the worker decides which by reopening.
            self.cap = None;
            return Err(Error::Camera {
                camera: self.spec.clone(),
                reason: "no frame (end of file or device disconnected)".into(),
            });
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
            return Err(Error::bad_file(&self.dir, "no images (png, jpg, bmp, pgm, ppm, tif)"));
        }
        Ok(())
    }

    fn grab(&mut self) -> Result<Option<RawImage>> {
        let Some(path) = self.files.get(self.next).cloned() else { return Ok(None) };
        self.next += 1;
        read_image(&path).map(Some)
    }
}
