//! Image files in and out of the pipeline.
//!
//! Reads 8- and 16-bit grayscale PNG and TIFF (RGB and alpha are converted to gray) into a
//! [`GrayImage`] of the input's own size, resamples it to the pipeline's fixed size (bilinear when
//! enlarging, area averaging when shrinking, each axis on its own), maps pipeline-size masks back to
//! the input's size, and writes 8-bit, 16-bit and RGB PNGs.
//!
//! Pixel centres sit at integer coordinates in both grids (the calibration contract), so pixel
//! `x` of a `dst`-wide row covers `[x·s, (x+1)·s)` of the `src`-wide row, with `s = src / dst`.

use std::fmt;
use std::path::Path;
use vesselnav_core::config::{PIPELINE_HEIGHT, PIPELINE_WIDTH};
use vesselnav_core::image::{Image, ImageF32, Mask};
use vesselnav_drivers::heap::boxed_zeroed;

/// A grayscale image of any size, as read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Bits per sample of the file (8 or 16; other depths are converted to 16).
    pub bits: u8,
    /// Row-major pixels scaled to the full 16-bit range (an 8-bit value `v` becomes `257·v`).
    pub pixels: Vec<u16>,
}

/// Errors of image input and output.
#[derive(Debug)]
#[non_exhaustive]
pub enum ImageIoError {
    /// The file could not be opened, read or written.
    Io(String),
    /// The file is not an image this program reads, or is corrupt.
    Decode(String),
    /// The image has no pixels.
    Empty,
    /// A buffer does not hold `width · height` pixels (or samples).
    SizeMismatch {
        /// Samples expected.
        expected: usize,
        /// Samples given.
        got: usize,
    },
}

impl fmt::Display for ImageIoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(m) => write!(f, "{m}"),
            Self::Decode(m) => write!(f, "cannot decode image: {m}"),
            Self::Empty => f.write_str("image has no pixels"),
            Self::SizeMismatch { expected, got } => {
                write!(f, "buffer has {got} samples, expected {expected}")
            }
        }
    }
}

impl std::error::Error for ImageIoError {}

impl From<ImageIoError> for crate::error::CliError {
    fn from(e: ImageIoError) -> Self {
        crate::error::cli_err(e)
    }
}

impl GrayImage {
    /// Reads a PNG or TIFF file (format from its content) as grayscale.
    pub fn read(path: &Path) -> Result<Self, ImageIoError> {
        let reader = image::ImageReader::open(path)
            .map_err(|e| ImageIoError::Io(format!("cannot open {}: {e}", path.display())))?
            .with_guessed_format()
            .map_err(|e| ImageIoError::Io(format!("cannot read {}: {e}", path.display())))?;
        let img = reader
            .decode()
            .map_err(|e| ImageIoError::Decode(format!("{}: {e}", path.display())))?;
        Self::from_dynamic(&img)
    }

    /// Decodes a PNG or TIFF held in memory (format from its content) as grayscale, like
    /// [`GrayImage::read`] does with a file's bytes.
    pub fn decode(bytes: &[u8]) -> Result<Self, ImageIoError> {
        let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| ImageIoError::Io(format!("cannot read image bytes: {e}")))?;
        let img = reader
            .decode()
            .map_err(|e| ImageIoError::Decode(e.to_string()))?;
        Self::from_dynamic(&img)
    }

    /// Converts a decoded image to grayscale (luma of RGB; alpha is dropped).
    pub fn from_dynamic(img: &image::DynamicImage) -> Result<Self, ImageIoError> {
        let (width, height) = (img.width() as usize, img.height() as usize);
        if width == 0 || height == 0 {
            return Err(ImageIoError::Empty);
        }
        let bits = match img.color() {
            image::ColorType::L8
            | image::ColorType::La8
            | image::ColorType::Rgb8
            | image::ColorType::Rgba8 => 8,
            _ => 16,
        };
        let pixels = img.to_luma16().into_raw();
        Ok(Self {
            width,
            height,
            bits,
            pixels,
        })
    }

    /// An image from 8-bit samples (scaled to 16 bits).
    pub fn from_u8(width: usize, height: usize, data: &[u8]) -> Result<Self, ImageIoError> {
        check_len(width * height, data.len())?;
        if data.is_empty() {
            return Err(ImageIoError::Empty);
        }
        Ok(Self {
            width,
            height,
            bits: 8,
            pixels: data.iter().map(|&v| v as u16 * 257).collect(),
        })
    }

    /// The pixels as floats in `[0, 1]`.
    pub fn to_unit_f32(&self) -> Vec<f32> {
        self.pixels
            .iter()
            .map(|&v| v as f32 / u16::MAX as f32)
            .collect()
    }

    /// Resamples into a `W × H` 16-bit image.
    pub fn resample_into<const W: usize, const H: usize>(&self, out: &mut Image<u16, W, H>) {
        let src: Vec<f32> = self.pixels.iter().map(|&v| v as f32).collect();
        let dst = resample(&src, self.width, self.height, W, H);
        for (o, v) in out.as_mut_slice().iter_mut().zip(dst) {
            *o = v.round().clamp(0.0, u16::MAX as f32) as u16;
        }
    }

    /// Resamples into a `W × H` float image with values in `[0, 1]`.
    pub fn resample_into_f32<const W: usize, const H: usize>(&self, out: &mut ImageF32<W, H>) {
        let dst = resample(&self.to_unit_f32(), self.width, self.height, W, H);
        out.as_mut_slice().copy_from_slice(&dst);
    }

    /// The image at the pipeline size, 16-bit, on the heap.
    pub fn to_pipeline_u16(&self) -> Box<Image<u16, PIPELINE_WIDTH, PIPELINE_HEIGHT>> {
        let mut out = boxed_zeroed::<Image<u16, PIPELINE_WIDTH, PIPELINE_HEIGHT>>();
        self.resample_into(&mut out);
        out
    }

    /// The image at the pipeline size, floats in `[0, 1]`, on the heap.
    pub fn to_pipeline_f32(&self) -> Box<ImageF32<PIPELINE_WIDTH, PIPELINE_HEIGHT>> {
        let mut out = boxed_zeroed::<ImageF32<PIPELINE_WIDTH, PIPELINE_HEIGHT>>();
        self.resample_into_f32(&mut out);
        out
    }

    /// The pixels as 8-bit samples (the high byte, rounded).
    pub fn to_u8(&self) -> Vec<u8> {
        self.pixels
            .iter()
            .map(|&v| ((v as u32 + 128) / 257).min(255) as u8)
            .collect()
    }
}

fn check_len(expected: usize, got: usize) -> Result<(), ImageIoError> {
    if expected == got {
        Ok(())
    } else {
        Err(ImageIoError::SizeMismatch { expected, got })
    }
}

/// Per-destination-sample weights along one axis: `(first source index, weights)`.
fn axis_weights(src: usize, dst: usize) -> Vec<(usize, Vec<f32>)> {
    let scale = src as f64 / dst as f64;
    (0..dst)
        .map(|d| {
            if scale > 1.0 {
                // Area averaging: the destination pixel covers [d·s, (d+1)·s) of the source.
                let (a, b) = (d as f64 * scale, (d as f64 + 1.0) * scale);
                let first = a.floor() as usize;
                let last = (b.ceil() as usize).min(src);
                let w = (first..last)
                    .map(|i| {
                        let lo = a.max(i as f64);
                        let hi = b.min(i as f64 + 1.0);
                        ((hi - lo).max(0.0) / scale) as f32
                    })
                    .collect();
                (first, w)
            } else {
                // Bilinear with pixel centres aligned, clamped at the borders.
                let c = ((d as f64 + 0.5) * scale - 0.5).clamp(0.0, (src - 1) as f64);
                let i0 = c.floor() as usize;
                let t = (c - i0 as f64) as f32;
                if i0 + 1 < src {
                    (i0, vec![1.0 - t, t])
                } else {
                    (i0, vec![1.0])
                }
            }
        })
        .collect()
}

/// Resamples a row-major `sw × sh` float buffer to `dw × dh`: separable, area averaging along an
/// axis that shrinks, bilinear along one that grows (identity when the sizes are equal).
pub fn resample(src: &[f32], sw: usize, sh: usize, dw: usize, dh: usize) -> Vec<f32> {
    if src.len() != sw * sh || sw == 0 || sh == 0 {
        return vec![0.0; dw * dh];
    }
    let wx = axis_weights(sw, dw);
    let wy = axis_weights(sh, dh);
    // Rows first: sh × dw.
    let mut tmp = vec![0.0f32; sh * dw];
    for y in 0..sh {
        let row = &src[y * sw..(y + 1) * sw];
        for (x, (first, w)) in wx.iter().enumerate() {
            tmp[y * dw + x] = w.iter().enumerate().map(|(k, &c)| c * row[first + k]).sum();
        }
    }
    let mut out = vec![0.0f32; dw * dh];
    for (y, (first, w)) in wy.iter().enumerate() {
        for x in 0..dw {
            out[y * dw + x] = w
                .iter()
                .enumerate()
                .map(|(k, &c)| c * tmp[(first + k) * dw + x])
                .sum();
        }
    }
    out
}

/// Maps a `W × H` mask to a `width × height` 8-bit mask (255 vessel, 0 background): the mask is
/// resampled as a 0/1 image and thresholded at one half, so edges stay smooth when enlarging.
pub fn mask_to_size<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    width: usize,
    height: usize,
) -> Vec<u8> {
    let src: Vec<f32> = mask
        .as_slice()
        .iter()
        .map(|&m| if m { 1.0 } else { 0.0 })
        .collect();
    resample(&src, W, H, width, height)
        .into_iter()
        .map(|v| if v >= 0.5 { 255 } else { 0 })
        .collect()
}

fn save(
    path: &Path,
    data: &[u8],
    width: usize,
    height: usize,
    color: image::ExtendedColorType,
) -> Result<(), ImageIoError> {
    if width == 0 || height == 0 {
        return Err(ImageIoError::Empty);
    }
    image::save_buffer_with_format(
        path,
        data,
        width as u32,
        height as u32,
        color,
        image::ImageFormat::Png,
    )
    .map_err(|e| ImageIoError::Io(format!("cannot write {}: {e}", path.display())))
}

/// Writes an 8-bit grayscale PNG.
pub fn write_png_u8(
    path: &Path,
    width: usize,
    height: usize,
    data: &[u8],
) -> Result<(), ImageIoError> {
    check_len(width * height, data.len())?;
    save(path, data, width, height, image::ExtendedColorType::L8)
}

/// Writes a 16-bit grayscale PNG.
pub fn write_png_u16(
    path: &Path,
    width: usize,
    height: usize,
    data: &[u16],
) -> Result<(), ImageIoError> {
    check_len(width * height, data.len())?;
    // PNG stores 16-bit samples big-endian; `save_buffer` takes native-endian bytes for L16.
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_ne_bytes()).collect();
    save(path, &bytes, width, height, image::ExtendedColorType::L16)
}

/// Writes an 8-bit RGB PNG from interleaved `r, g, b` samples.
pub fn write_png_rgb(
    path: &Path,
    width: usize,
    height: usize,
    rgb: &[u8],
) -> Result<(), ImageIoError> {
    check_len(width * height * 3, rgb.len())?;
    save(path, rgb, width, height, image::ExtendedColorType::Rgb8)
}

/// Writes a float image in `[0, 1]` (clamped) as an 8-bit PNG.
pub fn write_png_unit_f32(
    path: &Path,
    width: usize,
    height: usize,
    data: &[f32],
) -> Result<(), ImageIoError> {
    let bytes: Vec<u8> = data
        .iter()
        .map(|&v| {
            let v = if v.is_finite() { v } else { 0.0 };
            (v.clamp(0.0, 1.0) * 255.0).round() as u8
        })
        .collect();
    write_png_u8(path, width, height, &bytes)
}

/// Reads an 8-bit binary mask file (any nonzero sample counts as vessel) of any size.
pub fn read_mask(path: &Path) -> Result<(usize, usize, Vec<bool>), ImageIoError> {
    let g = GrayImage::read(path)?;
    let m = g.pixels.iter().map(|&v| v >= 0x8000).collect();
    Ok((g.width, g.height, m))
}

/// Reads a mask file of any size and resamples it to the pipeline size (threshold one half);
/// returns the input's width, height and the pipeline-size mask.
pub fn read_pipeline_mask(
    path: &Path,
) -> Result<(usize, usize, Box<Mask<PIPELINE_WIDTH, PIPELINE_HEIGHT>>), ImageIoError> {
    let (w, h, m) = read_mask(path)?;
    let src: Vec<f32> = m.iter().map(|&v| f32::from(u8::from(v))).collect();
    let mut mask = boxed_zeroed::<Mask<PIPELINE_WIDTH, PIPELINE_HEIGHT>>();
    for (d, v) in
        mask.as_mut_slice()
            .iter_mut()
            .zip(resample(&src, w, h, PIPELINE_WIDTH, PIPELINE_HEIGHT))
    {
        *d = v >= 0.5;
    }
    Ok((w, h, mask))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("vesselnav-imageio-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn png_round_trips_8_16_and_rgb() {
        let (w, h) = (5usize, 3usize);
        let d8: Vec<u8> = (0..15).map(|i| (i * 17) as u8).collect();
        let p = tmp("a8.png");
        write_png_u8(&p, w, h, &d8).unwrap();
        let g = GrayImage::read(&p).unwrap();
        assert_eq!((g.width, g.height, g.bits), (5, 3, 8));
        assert_eq!(g.to_u8(), d8);

        let d16: Vec<u16> = (0..15).map(|i| (i * 4001) as u16).collect();
        let p = tmp("a16.png");
        write_png_u16(&p, w, h, &d16).unwrap();
        let g = GrayImage::read(&p).unwrap();
        assert_eq!(g.bits, 16);
        assert_eq!(g.pixels, d16);

        let rgb: Vec<u8> = (0..15).flat_map(|i| [i as u8 * 10; 3]).collect();
        let p = tmp("rgb.png");
        write_png_rgb(&p, w, h, &rgb).unwrap();
        let g = GrayImage::read(&p).unwrap();
        let back = g.to_u8();
        for (i, &v) in back.iter().enumerate() {
            assert!((v as i32 - i as i32 * 10).abs() <= 1, "{i}: {v}");
        }
    }

    #[test]
    fn tiff_16_bit_reads() {
        let p = tmp("t16.tiff");
        let buf = image::ImageBuffer::<image::Luma<u16>, _>::from_fn(4, 2, |x, y| {
            image::Luma([(x * 1000 + y * 7) as u16])
        });
        buf.save(&p).unwrap();
        let g = GrayImage::read(&p).unwrap();
        assert_eq!((g.width, g.height, g.bits), (4, 2, 16));
        assert_eq!(g.pixels[5], 1007);
    }

    #[test]
    fn resample_identity_and_constant() {
        let src: Vec<f32> = (0..12).map(|i| i as f32).collect();
        assert_eq!(resample(&src, 4, 3, 4, 3), src);
        let c = vec![0.25f32; 300 * 200];
        for v in resample(&c, 300, 200, 256, 256) {
            assert!((v - 0.25).abs() < 1e-5);
        }
    }

    #[test]
    fn shrinking_by_two_averages_blocks() {
        // 4×2 → 2×1: each output is the mean of a 2×2 block.
        let src = [0.0, 2.0, 4.0, 6.0, 2.0, 4.0, 6.0, 8.0];
        let out = resample(&src, 4, 2, 2, 1);
        assert_eq!(out, vec![2.0, 6.0]);
    }

    #[test]
    fn enlarging_is_bilinear_with_aligned_centres() {
        let src = [0.0, 1.0];
        let out = resample(&src, 2, 1, 4, 1);
        // Centres of the output map to -0.25, 0.25, 0.75, 1.25 (clamped).
        assert_eq!(out, vec![0.0, 0.25, 0.75, 1.0]);
    }

    #[test]
    fn mask_maps_back_to_input_size() {
        let mut m = Mask::<4, 4>::filled(false);
        m.set(1, 1, true);
        m.set(2, 1, true);
        let big = mask_to_size(&m, 8, 8);
        assert_eq!(big.len(), 64);
        assert_eq!(big[2 * 8 + 3], 255);
        assert_eq!(big[7 * 8 + 7], 0);
        assert!(big.iter().all(|&v| v == 0 || v == 255));
    }

    #[test]
    fn pipeline_size_from_300() {
        let g = GrayImage::from_u8(300, 300, &vec![128u8; 300 * 300]).unwrap();
        let u = g.to_pipeline_u16();
        assert!(u.as_slice().iter().all(|&v| v == 128 * 257));
        let f = g.to_pipeline_f32();
        assert!(f
            .as_slice()
            .iter()
            .all(|&v| (v - 128.0 / 255.0).abs() < 1e-5));
    }

    #[test]
    fn bad_files_and_buffers_are_errors() {
        let p = tmp("junk.png");
        std::fs::write(&p, b"not an image").unwrap();
        assert!(GrayImage::read(&p).is_err());
        assert!(GrayImage::read(Path::new("/nonexistent/x.png")).is_err());
        assert!(write_png_u8(&tmp("x.png"), 3, 3, &[0; 8]).is_err());
        assert!(GrayImage::from_u8(0, 0, &[]).is_err());
    }
}
