//! Biplane recordings: a folder with a JSON manifest and one 16-bit PNG per plane and frame.
//!
//! ```text
//! REC/
//!   recording.json          the manifest (below)
//!   frames/a_000000.png     plane A, frame 0 (16-bit grayscale; 8-bit is accepted and scaled by 257)
//!   frames/b_000000.png     plane B, frame 0
//!   masks/a_000000.png      optional ground truth (8-bit, 255 = contrast), simulated recordings only
//! ```
//! The manifest (`format` = [`FORMAT_NAME`], `version` = [`FORMAT_VERSION`]):
//! ```json
//! {"format": "vesselnav-recording", "version": 1, "image_width": 256, "image_height": 256,
//!  "calibration": { ..the calibration contract.. },
//!  "frames": [{"a": {"seq": 1, "timestamp_us": 0, "file": "frames/a_000000.png", "mask": "masks/a_000000.png"},
//!              "b": {"seq": 1, "timestamp_us": 2000, "file": "frames/b_000000.png"}}, ..]}
//! ```
//! [`Recording::open`] validates everything it can without decoding pixels: format name and
//! version, a calibration with two valid views whose size matches the manifest, at least one frame,
//! strictly increasing sequence ids and timestamps per plane, relative file names inside the folder,
//! files that exist and whose PNG header has the manifest's size. The full description is
//! `docs/recording.md`.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Component, Path, PathBuf};
use vesselnav_core::geometry::Camera;
use vesselnav_core::image::ImageU16;
use vesselnav_drivers::calib::CalibrationFile;

/// The `format` field every manifest carries.
pub const FORMAT_NAME: &str = "vesselnav-recording";
/// The manifest version this reader and writer implement.
pub const FORMAT_VERSION: u32 = 1;
/// The manifest's file name inside a recording folder.
pub const MANIFEST_FILE: &str = "recording.json";

/// Why a recording could not be written, opened or read.
#[non_exhaustive]
#[derive(Debug)]
pub enum RecordingError {
    /// A file could not be read or written.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The manifest is not valid JSON of the expected shape.
    Json {
        /// The manifest.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// The `format` field is not [`FORMAT_NAME`].
    BadFormat(String),
    /// The `version` field is not [`FORMAT_VERSION`].
    BadVersion(u32),
    /// The calibration is unusable (view count, names, non-finite or invalid matrices).
    BadCalibration(String),
    /// The manifest lists no frames.
    Empty,
    /// A frame's file name is absolute or leaves the recording folder.
    BadPath {
        /// Frame index.
        frame: usize,
        /// The offending name.
        file: String,
    },
    /// A frame's file does not exist.
    MissingFile {
        /// Frame index.
        frame: usize,
        /// The missing file.
        path: PathBuf,
    },
    /// Sequence ids or timestamps of a plane do not strictly increase.
    NonMonotonic {
        /// `'A'` or `'B'`.
        plane: char,
        /// Index of the frame that does not follow its predecessor.
        frame: usize,
        /// `"seq"` or `"timestamp_us"`.
        field: &'static str,
    },
    /// An image (or the caller's buffer, or the calibration) does not have the manifest's size.
    SizeMismatch {
        /// What was checked (a file name or `"buffer"` or `"calibration"`).
        what: String,
        /// Expected `(width, height)`.
        expected: (u32, u32),
        /// Found `(width, height)`.
        got: (u32, u32),
    },
    /// A PNG could not be decoded or encoded, or has an unsupported pixel type.
    Image {
        /// The file.
        path: PathBuf,
        /// The codec's message.
        message: String,
    },
    /// A frame index past the end.
    OutOfRange {
        /// The index asked for.
        index: usize,
        /// Frames in the recording.
        len: usize,
    },
}

impl fmt::Display for RecordingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Json { path, message } => write!(f, "{}: malformed manifest: {message}", path.display()),
            Self::BadFormat(s) => write!(f, "not a recording: format is {s:?}, expected {FORMAT_NAME:?}"),
            Self::BadVersion(v) => write!(
                f,
                "unsupported recording version {v} (this reader implements version {FORMAT_VERSION})"
            ),
            Self::BadCalibration(m) => write!(f, "bad calibration in manifest: {m}"),
            Self::Empty => f.write_str("recording has no frames"),
            Self::BadPath { frame, file } => {
                write!(f, "frame {frame}: file name {file:?} must be relative and stay inside the recording")
            }
            Self::MissingFile { frame, path } => {
                write!(f, "frame {frame}: missing file {}", path.display())
            }
            Self::NonMonotonic { plane, frame, field } => write!(
                f,
                "plane {plane}, frame {frame}: {field} does not increase strictly from the previous frame"
            ),
            Self::SizeMismatch { what, expected, got } => write!(
                f,
                "{what}: size {}x{} does not match the recording's {}x{}",
                got.0, got.1, expected.0, expected.1
            ),
            Self::Image { path, message } => write!(f, "{}: {message}", path.display()),
            Self::OutOfRange { index, len } => {
                write!(f, "frame {index} out of range (recording has {len} frames)")
            }
        }
    }
}

impl std::error::Error for RecordingError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// Ground-truth masks of planes A and B, row-major (`true` = contrast).
pub type MaskPair = (Vec<bool>, Vec<bool>);

/// Timing of one plane's exposure in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlaneMeta {
    /// Trigger sequence id (strictly increasing per plane; gaps mean dropped frames).
    pub seq: u32,
    /// Exposure time stamp, microseconds from the start of the recording (strictly increasing).
    pub timestamp_us: u64,
}

/// Timing of both planes of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameMeta {
    /// Frame index in the recording, from 0.
    pub index: usize,
    /// Plane A.
    pub a: PlaneMeta,
    /// Plane B.
    pub b: PlaneMeta,
}

/// One plane's entry of a frame in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneEntry {
    /// Trigger sequence id.
    pub seq: u32,
    /// Time stamp, microseconds.
    pub timestamp_us: u64,
    /// The frame's PNG, relative to the recording folder.
    pub file: String,
    /// Optional ground-truth mask PNG (8-bit, 255 = contrast), relative to the folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mask: Option<String>,
}

/// One frame of the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameEntry {
    /// Plane A.
    pub a: PlaneEntry,
    /// Plane B.
    pub b: PlaneEntry,
}

/// The manifest, `recording.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always [`FORMAT_NAME`].
    pub format: String,
    /// Always [`FORMAT_VERSION`].
    pub version: u32,
    /// Frame width, pixels.
    pub image_width: u32,
    /// Frame height, pixels.
    pub image_height: u32,
    /// The calibration of both planes (the calibration file contract).
    pub calibration: CalibrationFile,
    /// The frames, in acquisition order.
    pub frames: Vec<FrameEntry>,
}

/// An opened, validated recording.
#[derive(Debug, Clone)]
pub struct Recording {
    dir: PathBuf,
    manifest: Manifest,
}

fn io_err(path: &Path, source: std::io::Error) -> RecordingError {
    RecordingError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn check_relative(frame: usize, file: &str) -> Result<(), RecordingError> {
    let p = Path::new(file);
    let ok = !file.is_empty() && p.components().all(|c| matches!(c, Component::Normal(_)));
    if ok {
        Ok(())
    } else {
        Err(RecordingError::BadPath {
            frame,
            file: file.to_string(),
        })
    }
}

/// Checks the calibration of a manifest: two views named A and B, valid cameras, matching size.
fn check_calibration(m: &Manifest) -> Result<(), RecordingError> {
    let c = &m.calibration;
    if c.views.len() != 2 {
        return Err(RecordingError::BadCalibration(format!(
            "{} views, expected 2 (A and B)",
            c.views.len()
        )));
    }
    for (v, name) in c.views.iter().zip(["A", "B"]) {
        if v.name != name {
            return Err(RecordingError::BadCalibration(format!(
                "view named {:?} where {name:?} was expected",
                v.name
            )));
        }
        Camera::new(v.k, v.r, v.t)
            .map_err(|e| RecordingError::BadCalibration(format!("view {name}: {e}")))?;
    }
    let expected = (m.image_width, m.image_height);
    let got = (c.image_width, c.image_height);
    if expected != got {
        return Err(RecordingError::SizeMismatch {
            what: "calibration".into(),
            expected,
            got,
        });
    }
    if m.image_width == 0 || m.image_height == 0 {
        return Err(RecordingError::SizeMismatch {
            what: "manifest".into(),
            expected,
            got: (0, 0),
        });
    }
    Ok(())
}

fn check_monotonic(frames: &[FrameEntry]) -> Result<(), RecordingError> {
    for (i, pair) in frames.windows(2).enumerate() {
        for (plane, prev, next) in [('A', &pair[0].a, &pair[1].a), ('B', &pair[0].b, &pair[1].b)] {
            if next.seq <= prev.seq {
                return Err(RecordingError::NonMonotonic {
                    plane,
                    frame: i + 1,
                    field: "seq",
                });
            }
            if next.timestamp_us <= prev.timestamp_us {
                return Err(RecordingError::NonMonotonic {
                    plane,
                    frame: i + 1,
                    field: "timestamp_us",
                });
            }
        }
    }
    Ok(())
}

/// Reads the size from a PNG's header without decoding its pixels.
fn png_size(path: &Path) -> Result<(u32, u32), RecordingError> {
    image::ImageReader::open(path)
        .map_err(|e| io_err(path, e))?
        .with_guessed_format()
        .map_err(|e| io_err(path, e))?
        .into_dimensions()
        .map_err(|e| RecordingError::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

impl Recording {
    /// Opens and validates the recording in folder `dir` (see the module documentation for what
    /// is checked). Reads every frame's PNG header once; pixels are decoded by
    /// [`Recording::load_frame`].
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, RecordingError> {
        let dir = dir.as_ref().to_path_buf();
        let path = dir.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| io_err(&path, e))?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|e| RecordingError::Json {
            path: path.clone(),
            message: e.to_string(),
        })?;
        Self::from_manifest(dir, manifest)
    }

    /// Validates an already parsed manifest whose files live under `dir`.
    pub fn from_manifest(dir: PathBuf, manifest: Manifest) -> Result<Self, RecordingError> {
        if manifest.format != FORMAT_NAME {
            return Err(RecordingError::BadFormat(manifest.format));
        }
        if manifest.version != FORMAT_VERSION {
            return Err(RecordingError::BadVersion(manifest.version));
        }
        check_calibration(&manifest)?;
        if manifest.frames.is_empty() {
            return Err(RecordingError::Empty);
        }
        check_monotonic(&manifest.frames)?;
        let expected = (manifest.image_width, manifest.image_height);
        for (i, f) in manifest.frames.iter().enumerate() {
            for entry in [&f.a, &f.b] {
                let files = std::iter::once(&entry.file).chain(entry.mask.as_ref());
                for file in files {
                    check_relative(i, file)?;
                    let p = dir.join(file);
                    if !p.is_file() {
                        return Err(RecordingError::MissingFile { frame: i, path: p });
                    }
                    let got = png_size(&p)?;
                    if got != expected {
                        return Err(RecordingError::SizeMismatch {
                            what: file.clone(),
                            expected,
                            got,
                        });
                    }
                }
            }
        }
        Ok(Self { dir, manifest })
    }

    /// The calibration of both planes.
    pub fn calibration(&self) -> &CalibrationFile {
        &self.manifest.calibration
    }

    /// The whole manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The recording's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Number of frames (at least 1).
    pub fn len(&self) -> usize {
        self.manifest.frames.len()
    }

    /// Always `false`: [`Recording::open`] rejects empty recordings.
    pub fn is_empty(&self) -> bool {
        self.manifest.frames.is_empty()
    }

    /// Frame size `(width, height)` in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.manifest.image_width, self.manifest.image_height)
    }

    /// Sequence ids and time stamps of frame `i`, or `None` past the end.
    pub fn frame_meta(&self, i: usize) -> Option<FrameMeta> {
        self.manifest.frames.get(i).map(|f| FrameMeta {
            index: i,
            a: PlaneMeta {
                seq: f.a.seq,
                timestamp_us: f.a.timestamp_us,
            },
            b: PlaneMeta {
                seq: f.b.seq,
                timestamp_us: f.b.timestamp_us,
            },
        })
    }

    fn entry(&self, i: usize) -> Result<&FrameEntry, RecordingError> {
        self.manifest
            .frames
            .get(i)
            .ok_or(RecordingError::OutOfRange {
                index: i,
                len: self.len(),
            })
    }

    /// Decodes frame `i` of both planes into row-major `Vec`s of `width · height` pixels.
    pub fn load_frame_vec(&self, i: usize) -> Result<(Vec<u16>, Vec<u16>), RecordingError> {
        let f = self.entry(i)?;
        Ok((self.read_u16(&f.a.file)?, self.read_u16(&f.b.file)?))
    }

    /// Decodes frame `i` of both planes into the caller's images. Errs with
    /// [`RecordingError::SizeMismatch`] when `W × H` is not the recording's size, before reading.
    pub fn load_frame<const W: usize, const H: usize>(
        &self,
        i: usize,
        a: &mut ImageU16<W, H>,
        b: &mut ImageU16<W, H>,
    ) -> Result<(), RecordingError> {
        let expected = self.size();
        if (W as u64, H as u64) != (expected.0 as u64, expected.1 as u64) {
            return Err(RecordingError::SizeMismatch {
                what: "buffer".into(),
                expected,
                got: (W as u32, H as u32),
            });
        }
        let f = self.entry(i)?;
        let pa = self.read_u16(&f.a.file)?;
        let pb = self.read_u16(&f.b.file)?;
        // Sizes were checked above and by `read_u16`, so these copies cannot fail.
        a.copy_from_slice(&pa)
            .map_err(|_| self.buffer_mismatch::<W, H>())?;
        b.copy_from_slice(&pb)
            .map_err(|_| self.buffer_mismatch::<W, H>())?;
        Ok(())
    }

    /// Decodes the ground-truth masks of frame `i` (`true` = contrast), or `None` when the
    /// recording has none for that frame.
    pub fn load_masks(&self, i: usize) -> Result<Option<MaskPair>, RecordingError> {
        let f = self.entry(i)?;
        match (&f.a.mask, &f.b.mask) {
            (Some(ma), Some(mb)) => {
                let a = self.read_u16(ma)?.iter().map(|&p| p > 0).collect();
                let b = self.read_u16(mb)?.iter().map(|&p| p > 0).collect();
                Ok(Some((a, b)))
            }
            _ => Ok(None),
        }
    }

    fn buffer_mismatch<const W: usize, const H: usize>(&self) -> RecordingError {
        RecordingError::SizeMismatch {
            what: "buffer".into(),
            expected: self.size(),
            got: (W as u32, H as u32),
        }
    }

    fn read_u16(&self, file: &str) -> Result<Vec<u16>, RecordingError> {
        let path = self.dir.join(file);
        let img = image::open(&path).map_err(|e| RecordingError::Image {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let got = (img.width(), img.height());
        if got != self.size() {
            return Err(RecordingError::SizeMismatch {
                what: file.to_string(),
                expected: self.size(),
                got,
            });
        }
        match img {
            image::DynamicImage::ImageLuma16(b) => Ok(b.into_raw()),
            image::DynamicImage::ImageLuma8(b) => Ok(b
                .into_raw()
                .into_iter()
                .map(|p| u16::from(p) * 257)
                .collect()),
            other => Err(RecordingError::Image {
                path,
                message: format!(
                    "unsupported pixel type {:?}, expected grayscale",
                    other.color()
                ),
            }),
        }
    }
}

/// Writes a recording folder frame by frame; [`RecordingWriter::finish`] writes the manifest.
#[derive(Debug)]
pub struct RecordingWriter {
    dir: PathBuf,
    manifest: Manifest,
}

/// Writes a row-major 16-bit grayscale PNG.
pub fn write_png_u16(path: &Path, w: u32, h: u32, px: &[u16]) -> Result<(), RecordingError> {
    let buf = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(w, h, px.to_vec())
        .ok_or_else(|| RecordingError::SizeMismatch {
            what: path.display().to_string(),
            expected: (w, h),
            got: (px.len() as u32, 1),
        })?;
    buf.save(path).map_err(|e| RecordingError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Writes a row-major 8-bit mask PNG (255 where `true`).
pub fn write_png_mask(path: &Path, w: u32, h: u32, m: &[bool]) -> Result<(), RecordingError> {
    let px: Vec<u8> = m.iter().map(|&b| if b { 255 } else { 0 }).collect();
    let buf =
        image::ImageBuffer::<image::Luma<u8>, Vec<u8>>::from_raw(w, h, px).ok_or_else(|| {
            RecordingError::SizeMismatch {
                what: path.display().to_string(),
                expected: (w, h),
                got: (m.len() as u32, 1),
            }
        })?;
    buf.save(path).map_err(|e| RecordingError::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

impl RecordingWriter {
    /// Creates folder `dir` (and `dir/frames`, `dir/masks`) for a recording of frames of the
    /// calibration's size.
    pub fn create(
        dir: impl AsRef<Path>,
        calibration: CalibrationFile,
    ) -> Result<Self, RecordingError> {
        let dir = dir.as_ref().to_path_buf();
        for sub in ["frames", "masks"] {
            let p = dir.join(sub);
            std::fs::create_dir_all(&p).map_err(|e| io_err(&p, e))?;
        }
        let manifest = Manifest {
            format: FORMAT_NAME.into(),
            version: FORMAT_VERSION,
            image_width: calibration.image_width,
            image_height: calibration.image_height,
            calibration,
            frames: Vec::new(),
        };
        Ok(Self { dir, manifest })
    }

    /// Number of frames written so far.
    pub fn len(&self) -> usize {
        self.manifest.frames.len()
    }

    /// `true` before the first frame.
    pub fn is_empty(&self) -> bool {
        self.manifest.frames.is_empty()
    }

    /// Writes one frame: the two planes' pixels (row-major, `width · height` each), their timing,
    /// and optionally their ground-truth masks.
    pub fn push_frame(
        &mut self,
        meta: (PlaneMeta, PlaneMeta),
        pixels: (&[u16], &[u16]),
        masks: Option<(&[bool], &[bool])>,
    ) -> Result<(), RecordingError> {
        let i = self.manifest.frames.len();
        let (w, h) = (self.manifest.image_width, self.manifest.image_height);
        let n = w as usize * h as usize;
        for len in [pixels.0.len(), pixels.1.len()]
            .into_iter()
            .chain(masks.iter().flat_map(|m| [m.0.len(), m.1.len()]))
        {
            if len != n {
                return Err(RecordingError::SizeMismatch {
                    what: format!("frame {i}"),
                    expected: (w, h),
                    got: (len as u32, 1),
                });
            }
        }
        let mut entries = Vec::with_capacity(2);
        for (plane, m, px, mask) in [
            ('a', meta.0, pixels.0, masks.map(|m| m.0)),
            ('b', meta.1, pixels.1, masks.map(|m| m.1)),
        ] {
            let file = format!("frames/{plane}_{i:06}.png");
            write_png_u16(&self.dir.join(&file), w, h, px)?;
            let mask = match mask {
                Some(mk) => {
                    let name = format!("masks/{plane}_{i:06}.png");
                    write_png_mask(&self.dir.join(&name), w, h, mk)?;
                    Some(name)
                }
                None => None,
            };
            entries.push(PlaneEntry {
                seq: m.seq,
                timestamp_us: m.timestamp_us,
                file,
                mask,
            });
        }
        let b = entries.pop().expect("two entries");
        let a = entries.pop().expect("two entries");
        self.manifest.frames.push(FrameEntry { a, b });
        if let Err(e) = check_monotonic(&self.manifest.frames) {
            self.manifest.frames.pop();
            return Err(e);
        }
        Ok(())
    }

    /// Writes the manifest and returns the validated recording.
    pub fn finish(self) -> Result<Recording, RecordingError> {
        let path = self.dir.join(MANIFEST_FILE);
        let text =
            serde_json::to_string_pretty(&self.manifest).map_err(|e| RecordingError::Json {
                path: path.clone(),
                message: e.to_string(),
            })?;
        std::fs::write(&path, text).map_err(|e| io_err(&path, e))?;
        Recording::open(&self.dir)
    }
}
