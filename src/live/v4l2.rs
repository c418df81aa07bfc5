//! What a V4L2 camera can deliver, asked of the kernel as `v4l2-ctl --list-formats-ext` does:
//! `VIDIOC_QUERYCAP` (is it a capture device? UVC cameras also have metadata nodes, which are
//! not), then `VIDIOC_ENUM_FMT`, `VIDIOC_ENUM_FRAMESIZES` and `VIDIOC_ENUM_FRAMEINTERVALS`.
//!
//! The only `unsafe` in deskrange: four `ioctl` calls on a file this module opened, each with a
//! `#[repr(C)]` struct laid out as `linux/videodev2.h` declares it (sizes checked in the tests).
//! Linux only; elsewhere every device reads as "not a V4L2 device".

#![allow(unsafe_code)]

use std::fs::File;
use std::path::{Path, PathBuf};

/// Why a device could not be described.
#[derive(Debug, thiserror::Error)]
pub enum V4l2Error {
    /// It cannot be opened.
    #[error("{path}: cannot open it: {source}")]
    Open {
        /// The device.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// It answers no V4L2 query (not a video device).
    #[error("{path}: not a V4L2 device ({source})")]
    NotV4l2 {
        /// The device.
        path: PathBuf,
        /// What the query returned.
        #[source]
        source: std::io::Error,
    },
}

/// Frame sizes of one format.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameSizes {
    /// A list of sizes, each with its frame rates (frames per second, highest first).
    Discrete(Vec<([u32; 2], Vec<f64>)>),
    /// Any size from `min` to `max` in `step`s.
    Stepwise {
        /// Smallest `[w, h]`.
        min: [u32; 2],
        /// Largest `[w, h]`.
        max: [u32; 2],
        /// Step `[w, h]`.
        step: [u32; 2],
    },
}

/// One pixel format.
#[derive(Debug, Clone, PartialEq)]
pub struct FormatInfo {
    /// The FourCC (`MJPG`, `YUYV`).
    pub fourcc: String,
    /// The driver's description.
    pub description: String,
    /// Its sizes.
    pub sizes: FrameSizes,
}

/// A capture device and what it delivers.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    /// `/dev/videoN`.
    pub path: PathBuf,
    /// The card's name.
    pub card: String,
    /// The driver (`uvcvideo`).
    pub driver: String,
    /// Its formats.
    pub formats: Vec<FormatInfo>,
}

const V4L2_CAP_VIDEO_CAPTURE: u32 = 0x0000_0001;
const V4L2_CAP_VIDEO_CAPTURE_MPLANE: u32 = 0x0000_1000;
const V4L2_CAP_DEVICE_CAPS: u32 = 0x8000_0000;
const V4L2_BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
const V4L2_FRMSIZE_TYPE_DISCRETE: u32 = 1;
const V4L2_FRMIVAL_TYPE_DISCRETE: u32 = 1;
/// Enumerations stop here whatever a driver answers.
const MAX_ENTRIES: u32 = 256;

#[repr(C)]
#[derive(Default)]
struct Capability {
    driver: [u8; 16],
    card: [u8; 32],
    bus_info: [u8; 32],
    version: u32,
    capabilities: u32,
    device_caps: u32,
    reserved: [u32; 3],
}

#[repr(C)]
#[derive(Default)]
struct FmtDesc {
    index: u32,
    type_: u32,
    flags: u32,
    description: [u8; 32],
    pixelformat: u32,
    mbus_code: u32,
    reserved: [u32; 3],
}

#[repr(C)]
#[derive(Default)]
struct FrmSizeEnum {
    index: u32,
    pixel_format: u32,
    type_: u32,
    /// `discrete {width, height}` or `stepwise {min_w, max_w, step_w, min_h, max_h, step_h}`.
    size: [u32; 6],
    reserved: [u32; 2],
}

#[repr(C)]
#[derive(Default)]
struct FrmIvalEnum {
    index: u32,
    pixel_format: u32,
    width: u32,
    height: u32,
    type_: u32,
    /// `discrete {num, den}` or `stepwise {min, max, step}` fractions.
    interval: [u32; 6],
    reserved: [u32; 2],
}

/// `_IOC(dir, 'V', nr, size)` as `asm-generic/ioctl.h` builds it.
const fn ioc(dir: u32, nr: u32, size: usize) -> u32 {
    (dir << 30) | ((size as u32) << 16) | ((b'V' as u32) << 8) | nr
}
const IOC_READ: u32 = 2;
const IOC_READ_WRITE: u32 = 3;
const VIDIOC_QUERYCAP: u32 = ioc(IOC_READ, 0, size_of::<Capability>());
const VIDIOC_ENUM_FMT: u32 = ioc(IOC_READ_WRITE, 2, size_of::<FmtDesc>());
const VIDIOC_ENUM_FRAMESIZES: u32 = ioc(IOC_READ_WRITE, 74, size_of::<FrmSizeEnum>());
const VIDIOC_ENUM_FRAMEINTERVALS: u32 = ioc(IOC_READ_WRITE, 75, size_of::<FrmIvalEnum>());

/// One `ioctl(fd, request, arg)`; the error is `errno`.
#[cfg(target_os = "linux")]
fn ioctl<T>(file: &File, request: u32, arg: &mut T) -> std::io::Result<()> {
    use std::os::fd::AsRawFd as _;
    // SAFETY: `file` is open for the call's duration, `arg` is a live, exclusively borrowed
    // `#[repr(C)]` struct of the size `request` encodes (the `ioc` constants above), which the
    // kernel reads and writes within its bounds.
    let rc = unsafe {
        libc::ioctl(
            file.as_raw_fd(),
            libc::Ioctl::from(request),
            std::ptr::from_mut(arg),
        )
    };
    if rc < 0 {
        Err(std::io::Error::last_os_error())
    } else {
        Ok(())
    }
}

#[cfg(not(target_os = "linux"))]
fn ioctl<T>(_file: &File, _request: u32, _arg: &mut T) -> std::io::Result<()> {
    Err(std::io::Error::from(std::io::ErrorKind::Unsupported))
}

fn text(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(bytes.get(..end).unwrap_or_default()).into_owned()
}

/// `MJPG` from its little-endian code (`v4l2_fourcc`); non-printable bytes as `?`.
pub fn fourcc_text(code: u32) -> String {
    code.to_le_bytes()
        .iter()
        .map(|&b| {
            if b.is_ascii_graphic() || b == b' ' {
                char::from(b)
            } else {
                '?'
            }
        })
        .collect::<String>()
        .trim_end()
        .to_owned()
}

/// Frame rates of one size, highest first (from the discrete intervals; a stepwise range gives
/// its fastest and slowest).
fn frame_rates(file: &File, pixel_format: u32, size: [u32; 2]) -> Vec<f64> {
    let mut rates = Vec::new();
    for index in 0..MAX_ENTRIES {
        let mut e = FrmIvalEnum {
            index,
            pixel_format,
            width: size[0],
            height: size[1],
            ..FrmIvalEnum::default()
        };
        if ioctl(file, VIDIOC_ENUM_FRAMEINTERVALS, &mut e).is_err() {
            break;
        }
        let fracs: &[[u32; 2]] = if e.type_ == V4L2_FRMIVAL_TYPE_DISCRETE {
            &[[e.interval[0], e.interval[1]]]
        } else {
            &[
                [e.interval[0], e.interval[1]],
                [e.interval[2], e.interval[3]],
            ]
        };
        rates.extend(
            fracs
                .iter()
                .filter(|[num, den]| *num > 0 && *den > 0)
                .map(|[num, den]| f64::from(*den) / f64::from(*num)),
        );
        if e.type_ != V4L2_FRMIVAL_TYPE_DISCRETE {
            break;
        }
    }
    rates.sort_by(|a, b| b.total_cmp(a));
    rates.dedup();
    rates
}

fn frame_sizes(file: &File, pixel_format: u32) -> FrameSizes {
    let mut discrete = Vec::new();
    for index in 0..MAX_ENTRIES {
        let mut e = FrmSizeEnum {
            index,
            pixel_format,
            ..FrmSizeEnum::default()
        };
        if ioctl(file, VIDIOC_ENUM_FRAMESIZES, &mut e).is_err() {
            break;
        }
        if e.type_ != V4L2_FRMSIZE_TYPE_DISCRETE {
            let [min_w, max_w, step_w, min_h, max_h, step_h] = e.size;
            return FrameSizes::Stepwise {
                min: [min_w, min_h],
                max: [max_w, max_h],
                step: [step_w, step_h],
            };
        }
        let size = [e.size[0], e.size[1]];
        discrete.push((size, frame_rates(file, pixel_format, size)));
    }
    FrameSizes::Discrete(discrete)
}

/// Describe `path`; `Ok(None)` for a V4L2 node that captures no video (a UVC metadata node, an
/// output or a codec device).
///
/// # Errors
/// It cannot be opened, or it is not a V4L2 device.
pub fn describe(path: &Path) -> Result<Option<CameraInfo>, V4l2Error> {
    let file = File::options()
        .read(true)
        .write(true)
        .open(path)
        .map_err(|source| V4l2Error::Open {
            path: path.to_owned(),
            source,
        })?;
    let mut cap = Capability::default();
    ioctl(&file, VIDIOC_QUERYCAP, &mut cap).map_err(|source| V4l2Error::NotV4l2 {
        path: path.to_owned(),
        source,
    })?;
    let caps = if cap.capabilities & V4L2_CAP_DEVICE_CAPS != 0 {
        cap.device_caps
    } else {
        cap.capabilities
    };
    if caps & (V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_VIDEO_CAPTURE_MPLANE) == 0 {
        return Ok(None);
    }
    let mut formats = Vec::new();
    for index in 0..MAX_ENTRIES {
        let mut d = FmtDesc {
            index,
            type_: V4L2_BUF_TYPE_VIDEO_CAPTURE,
            ..FmtDesc::default()
        };
        if ioctl(&file, VIDIOC_ENUM_FMT, &mut d).is_err() {
            break;
        }
        formats.push(FormatInfo {
            fourcc: fourcc_text(d.pixelformat),
            description: text(&d.description),
            sizes: frame_sizes(&file, d.pixelformat),
        });
    }
    Ok(Some(CameraInfo {
        path: path.to_owned(),
        card: text(&cap.card),
        driver: text(&cap.driver),
        formats,
    }))
}

/// The `/dev/videoN` nodes, in N's order.
pub fn video_nodes() -> Vec<PathBuf> {
    let mut nodes: Vec<(u32, PathBuf)> = std::fs::read_dir("/dev")
        .map(|d| {
            d.filter_map(Result::ok)
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    let n = name.strip_prefix("video")?.parse::<u32>().ok()?;
                    Some((n, e.path()))
                })
                .collect()
        })
        .unwrap_or_default();
    nodes.sort();
    nodes.into_iter().map(|(_, p)| p).collect()
}

/// Every video node described: the capture devices, how many nodes capture no video (UVC
/// metadata nodes), and the nodes that could not be asked (e.g. no permission).
pub fn capture_devices() -> (Vec<CameraInfo>, usize, Vec<V4l2Error>) {
    let (mut cameras, mut other, mut errors) = (Vec::new(), 0, Vec::new());
    for node in video_nodes() {
        match describe(&node) {
            Ok(Some(c)) => cameras.push(c),
            Ok(None) => other += 1,
            Err(e) => errors.push(e),
        }
    }
    (cameras, other, errors)
}

impl std::fmt::Display for CameraInfo {
    /// `v4l2-ctl --list-formats-ext`-like: the device, then each format with its sizes and rates.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{}  {} ({})",
            self.path.display(),
            self.card,
            self.driver
        )?;
        if self.formats.is_empty() {
            writeln!(f, "  no formats listed")?;
        }
        for format in &self.formats {
            writeln!(f, "  {} ({})", format.fourcc, format.description)?;
            match &format.sizes {
                FrameSizes::Discrete(sizes) => {
                    for ([w, h], rates) in sizes {
                        let rates: Vec<String> = rates.iter().map(|r| format!("{r:.4}")).collect();
                        let rates: Vec<&str> = rates
                            .iter()
                            .map(|r| r.trim_end_matches('0').trim_end_matches('.'))
                            .collect();
                        if rates.is_empty() {
                            writeln!(f, "    {w}x{h}")?;
                        } else {
                            writeln!(f, "    {w}x{h} @ {} fps", rates.join(", "))?;
                        }
                    }
                }
                FrameSizes::Stepwise { min, max, step } => writeln!(
                    f,
                    "    {}x{} to {}x{} in steps of {}x{}",
                    min[0], min[1], max[0], max[1], step[0], step[1]
                )?,
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_structs_and_requests_match_videodev2_h() {
        // Sizes and request numbers as the kernel headers give them (x86-64 and arm64 alike).
        assert_eq!(size_of::<Capability>(), 104);
        assert_eq!(size_of::<FmtDesc>(), 64);
        assert_eq!(size_of::<FrmSizeEnum>(), 44);
        assert_eq!(size_of::<FrmIvalEnum>(), 52);
        assert_eq!(VIDIOC_QUERYCAP, 0x8068_5600);
        assert_eq!(VIDIOC_ENUM_FMT, 0xc040_5602);
        assert_eq!(VIDIOC_ENUM_FRAMESIZES, 0xc02c_564a);
        assert_eq!(VIDIOC_ENUM_FRAMEINTERVALS, 0xc034_564b);
    }

    #[test]
    fn fourccs_read_as_text() {
        assert_eq!(fourcc_text(u32::from_le_bytes(*b"MJPG")), "MJPG");
        assert_eq!(fourcc_text(u32::from_le_bytes(*b"YUYV")), "YUYV");
        assert_eq!(fourcc_text(u32::from_le_bytes(*b"Y8  ")), "Y8");
        assert_eq!(fourcc_text(u32::from_le_bytes([b'H', 0, 1, b'4'])), "H??4");
    }

    #[test]
    fn a_file_that_is_no_camera_is_named() {
        // /dev/null answers the query with ENOTTY: a real ioctl, refused.
        match describe(Path::new("/dev/null")) {
            Err(e @ V4l2Error::NotV4l2 { .. }) => {
                assert!(
                    e.to_string().contains("/dev/null: not a V4L2 device"),
                    "{e}"
                );
            }
            other => panic!("{other:?}"),
        }
        match describe(Path::new("/dev/video-none")) {
            Err(e @ V4l2Error::Open { .. }) => assert!(e.to_string().contains("video-none")),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_listing_reads_like_v4l2_ctl() {
        let info = CameraInfo {
            path: PathBuf::from("/dev/video0"),
            card: "HD Webcam".to_owned(),
            driver: "uvcvideo".to_owned(),
            formats: vec![
                FormatInfo {
                    fourcc: "MJPG".to_owned(),
                    description: "Motion-JPEG".to_owned(),
                    sizes: FrameSizes::Discrete(vec![
                        ([1280, 720], vec![30.0, 15.0]),
                        ([640, 480], vec![30.0, 29.97]),
                    ]),
                },
                FormatInfo {
                    fourcc: "YUYV".to_owned(),
                    description: "YUYV 4:2:2".to_owned(),
                    sizes: FrameSizes::Stepwise {
                        min: [160, 120],
                        max: [1920, 1080],
                        step: [2, 2],
                    },
                },
            ],
        };
        assert_eq!(
            info.to_string(),
            "/dev/video0  HD Webcam (uvcvideo)\n  MJPG (Motion-JPEG)\n    1280x720 @ 30, 15 fps\n    640x480 @ 30, 29.97 fps\n  YUYV (YUYV 4:2:2)\n    160x120 to 1920x1080 in steps of 2x2\n"
        );
    }
}
