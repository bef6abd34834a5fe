//! Video in and out: MP4/H.264 files (through the `ffmpeg` CLI) and folders of PNG/JPEG frames.
//!
//! In: a path — a video file (anything Debian's FFmpeg decodes; MP4/H.264 is the target, since
//! that is what video world models emit) or a folder of numbered `.png`/`.jpg`/`.jpeg` frames.
//! Out: [`VideoInfo`] (size in pixels, frames per second, frame count) from [`probe`], and a
//! stream of [`Frame`]s (8-bit RGB, row-major, top-left origin, `width * height * 3` bytes) from
//! [`open`], one frame in memory at a time. [`VideoWriter`] writes RGB frames to an H.264 MP4.
//!
//! ## Why the ffmpeg CLI over a pipe, not libav* linked in
//!
//! We drive the `ffmpeg`/`ffprobe` programs over pipes (`-f rawvideo -pix_fmt rgb24 pipe:1`)
//! instead of linking the libav* libraries (`ffmpeg-next`). Both decode the same streams with the
//! same FFmpeg code (Debian's 5.1 build, including x264's High-profile B-frame output, which the
//! pure-Rust `openh264` route mis-decodes), but the CLI route needs no `-dev` packages, no
//! `libclang`/bindgen at build time and no `unsafe` FFI in this crate, so `host-planner` builds on
//! a bare machine and only the programs are needed at run time, found on `PATH`. A corrupt or
//! hostile input crashes, at worst, a child process, not the planner. The cost is one copy of each
//! frame through a pipe (2.7 MB for 1280x704, well under a millisecond) next to ~10 ms or more of
//! detection per frame, and having to parse `ffprobe`'s text output — a small, tested parser.
//! Linking libav* would pay off for hardware decoding or frame-accurate seeking, neither of
//! which the planner needs: it reads each dream once, front to back.
//!
//! ## Errors
//!
//! Every [`VideoError`] names the file and, while streaming, the frame index (0-based) at fault:
//! a missing file, a file `ffprobe` cannot read (not a video, or an MP4 truncated before its
//! index), a stream that ends early (truncated data: fewer frames than the container declares),
//! an undecodable image in a frame folder, or frames of a different size. A missing `ffmpeg`
//! says how to install it (`apt-get install ffmpeg`).
//!
//! ```no_run
//! # fn main() -> Result<(), host_planner::video::VideoError> {
//! let info = host_planner::video::probe("dream.mp4")?;
//! for frame in host_planner::video::open("dream.mp4")? {
//!     let frame = frame?;
//!     assert_eq!(frame.data.len(), (info.width * info.height * 3) as usize);
//! }
//! # Ok(())
//! # }
//! ```

mod error;
mod ffmpeg;
mod folder;

use std::path::{Path, PathBuf};

pub use error::VideoError;
pub use ffmpeg::{ffmpeg_available, FfmpegReader, VideoWriter, WriterOptions};
pub use folder::{list_frame_files, read_image, FolderReader};

/// One decoded frame: 8-bit RGB, row-major, top-left origin.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// 0-based index of the frame in its video or folder.
    pub index: u64,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes, R G B.
    pub data: Vec<u8>,
}

impl Frame {
    /// A frame filled with one colour.
    pub fn filled(index: u64, width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let n = width as usize * height as usize;
        let mut data = Vec::with_capacity(n * 3);
        for _ in 0..n {
            data.extend_from_slice(&rgb);
        }
        Self { index, width, height, data }
    }

    /// The RGB value at pixel (x, y), or `None` outside the frame.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }
}

/// What [`probe`] finds out about a video or frame folder.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Frames per second (the container's average rate; for folders, the rate given to
    /// [`probe_folder`] or [`DEFAULT_FOLDER_FPS`]).
    pub fps: f64,
    /// Number of frames: as counted by `ffprobe` for files, the number of image files for folders.
    pub frame_count: u64,
    /// Codec name (`h264`, …) for files, `png`/`jpeg` for folders.
    pub codec: String,
}

/// Frame rate assumed for a frame folder when none is given (Cosmos-Predict 2.5 outputs 16 fps).
pub const DEFAULT_FOLDER_FPS: f64 = 16.0;

/// A stream of frames from a video file or a frame folder.
#[derive(Debug)]
pub enum VideoReader {
    /// Frames decoded by an `ffmpeg` child process.
    File(FfmpegReader),
    /// Frames decoded from image files.
    Folder(FolderReader),
}

impl VideoReader {
    /// What was probed when the reader was opened.
    pub fn info(&self) -> &VideoInfo {
        match self {
            Self::File(r) => r.info(),
            Self::Folder(r) => r.info(),
        }
    }
}

impl Iterator for VideoReader {
    type Item = Result<Frame, VideoError>;

    fn next(&mut self) -> Option<Self::Item> {
        match self {
            Self::File(r) => r.next(),
            Self::Folder(r) => r.next(),
        }
    }
}

/// `out` = the 2×2 means of `frame`: `out` is `frame.width / 2` × `frame.height / 2` (a last odd
/// column or row of `frame` is left out). Used where a frame is stored or encoded at half size.
pub fn halve(frame: &Frame, out: &mut Frame) {
    let (w, ow, oh) = (frame.width as usize, out.width as usize, out.height as usize);
    out.index = frame.index;
    for (y, row) in out.data.chunks_exact_mut(ow * 3).take(oh).enumerate() {
        let r0 = &frame.data[2 * y * w * 3..][..ow * 6];
        let r1 = &frame.data[(2 * y + 1) * w * 3..][..ow * 6];
        // Whole pixels at a time, without index arithmetic: the compiler vectorises this loop.
        for ((o, a), b) in row.chunks_exact_mut(3).zip(r0.chunks_exact(6)).zip(r1.chunks_exact(6)) {
            for c in 0..3 {
                let sum = u16::from(a[c]) + u16::from(a[c + 3]) + u16::from(b[c]) + u16::from(b[c + 3]);
                o[c] = ((sum + 2) >> 2) as u8;
            }
        }
    }
}

/// Frames read ahead on a thread of their own, at most `depth` of them waiting: the decoder
/// (ffmpeg's process, or the image decoder) works on the next frames while the caller processes
/// this one, instead of waiting for the caller to read (a pipe holds 64 KiB, a frame 2.7 MB).
/// Memory: `depth` frames more. Dropping it stops the thread (the decoder is then dropped:
/// ffmpeg is killed and reaped by the reader's own drop).
pub struct Prefetch {
    rx: Option<std::sync::mpsc::Receiver<Result<Frame, VideoError>>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Prefetch {
    /// Starts reading `reader` ahead.
    pub fn new(mut reader: VideoReader, depth: usize) -> Self {
        let (tx, rx) = std::sync::mpsc::sync_channel(depth.max(1));
        let thread = std::thread::Builder::new()
            .name("video-prefetch".into())
            .spawn(move || {
                for item in reader.by_ref() {
                    let stop = item.is_err();
                    if tx.send(item).is_err() || stop {
                        break;
                    }
                }
            })
            .ok();
        Self { rx: Some(rx), thread }
    }
}

impl Iterator for Prefetch {
    type Item = Result<Frame, VideoError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.rx.as_ref()?.recv().ok()
    }
}

impl Drop for Prefetch {
    fn drop(&mut self) {
        // Closing the channel makes the thread's next send fail: it ends and drops the reader.
        self.rx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Probe a video file or a frame folder (folders at [`DEFAULT_FOLDER_FPS`]).
pub fn probe(path: impl AsRef<Path>) -> Result<VideoInfo, VideoError> {
    let path = path.as_ref();
    if path.is_dir() {
        probe_folder(path, DEFAULT_FOLDER_FPS)
    } else {
        ffmpeg::probe_file(path)
    }
}

/// Probe a frame folder: the size of its first frame, its number of frames, and `fps`.
pub fn probe_folder(path: impl AsRef<Path>, fps: f64) -> Result<VideoInfo, VideoError> {
    folder::probe(path.as_ref(), fps)
}

/// Open a video file or a frame folder for streaming (folders at [`DEFAULT_FOLDER_FPS`]).
pub fn open(path: impl AsRef<Path>) -> Result<VideoReader, VideoError> {
    let path = path.as_ref();
    if path.is_dir() {
        Ok(VideoReader::Folder(FolderReader::open(path, DEFAULT_FOLDER_FPS)?))
    } else {
        Ok(VideoReader::File(FfmpegReader::open(path)?))
    }
}

fn not_found(path: &Path) -> VideoError {
    VideoError::NotFound { path: PathBuf::from(path) }
}
