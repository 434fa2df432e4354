//! A minimal Matroska stream of raw RGBA frames, each at its own time: how rendered
//! frames reach ffmpeg with the input's timestamps (a raw pipe only has a constant
//! rate, which would move every frame of a variable-rate or late-starting clip).
//!
//! Matroska is EBML: every element is an ID, its body's size as a variable-length
//! integer (the count of leading zero bits + 1 gives its length in bytes, the rest is
//! the value) and the body. The stream is an EBML header, then a Segment of unknown
//! size (a pipe cannot be sought back into) holding the Info (a time unit of one
//! microsecond), one video track (`V_UNCOMPRESSED`, colour space `RGBA`) and one
//! Cluster per frame: the frame's time and a SimpleBlock with its pixels.
//!
//! ```
//! use facemirror::matroska::size_vint;
//! assert_eq!(size_vint(5), vec![0x85]);
//! assert_eq!(size_vint(500), vec![0x41, 0xF4]); // 0b01 marker, then 500
//! ```

/// `n` as an EBML size: the shortest variable-length integer that holds it (all ones
/// is reserved for "unknown").
pub fn size_vint(n: u64) -> Vec<u8> {
    let len = (1..=8).find(|&l| n < (1u64 << (7 * l)) - 1).unwrap_or(8);
    let marked = n | (1u64 << (7 * len));
    marked.to_be_bytes()[8 - len..].to_vec()
}

fn element(id: &[u8], body: &[u8]) -> Vec<u8> {
    let mut e = id.to_vec();
    e.extend(size_vint(body.len() as u64));
    e.extend_from_slice(body);
    e
}

fn uint(id: &[u8], v: u64) -> Vec<u8> {
    let bytes = v.to_be_bytes();
    let skip = (v.leading_zeros() / 8).min(7) as usize;
    element(id, &bytes[skip..])
}

/// Nanoseconds per tick of the stream's times: one microsecond.
const TIMESTAMP_SCALE_NS: u64 = 1000;

/// The stream's start: EBML header, Segment (size unknown), Info and the one track.
pub fn header(width: u32, height: u32) -> Vec<u8> {
    let ebml = [
        uint(&[0x42, 0x86], 1),              // EBMLVersion
        uint(&[0x42, 0xF7], 1),              // EBMLReadVersion
        uint(&[0x42, 0xF2], 4),              // EBMLMaxIDLength
        uint(&[0x42, 0xF3], 8),              // EBMLMaxSizeLength
        element(&[0x42, 0x82], b"matroska"), // DocType
        uint(&[0x42, 0x87], 4),              // DocTypeVersion
        uint(&[0x42, 0x85], 2),              // DocTypeReadVersion
    ]
    .concat();
    let mut out = element(&[0x1A, 0x45, 0xDF, 0xA3], &ebml);
    // Segment, of unknown size.
    out.extend_from_slice(&[
        0x18, 0x53, 0x80, 0x67, 0x01, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF,
    ]);
    let info = [
        uint(&[0x2A, 0xD7, 0xB1], TIMESTAMP_SCALE_NS), // TimestampScale
        element(&[0x4D, 0x80], b"facemirror"),         // MuxingApp
        element(&[0x57, 0x41], b"facemirror"),         // WritingApp
    ]
    .concat();
    out.extend(element(&[0x15, 0x49, 0xA9, 0x66], &info));
    let video = [
        uint(&[0xB0], width as u64),           // PixelWidth
        uint(&[0xBA], height as u64),          // PixelHeight
        element(&[0x2E, 0xB5, 0x24], b"RGBA"), // ColourSpace
    ]
    .concat();
    let track = [
        uint(&[0xD7], 1),                    // TrackNumber
        uint(&[0x73, 0xC5], 1),              // TrackUID
        uint(&[0x83], 1),                    // TrackType: video
        uint(&[0x9C], 0),                    // FlagLacing
        element(&[0x86], b"V_UNCOMPRESSED"), // CodecID
        element(&[0xE0], &video),            // Video
    ]
    .concat();
    out.extend(element(
        &[0x16, 0x54, 0xAE, 0x6B],
        &element(&[0xAE], &track),
    ));
    out
}

/// The start of one frame's Cluster, to be followed by the frame's `frame_len` bytes of
/// RGBA: the cluster's time in microseconds and the head of a SimpleBlock (track 1, no
/// offset from the cluster's time, a key frame). The pixels are written after it as they
/// are, not copied in.
pub fn frame_head(time_us: u64, frame_len: usize) -> Vec<u8> {
    let time = uint(&[0xE7], time_us); // Timestamp
    let block_head = [0x81, 0x00, 0x00, 0x80];
    let block_len = (block_head.len() + frame_len) as u64;
    let mut simple = vec![0xA3];
    simple.extend(size_vint(block_len));
    let cluster_len = (time.len() + simple.len()) as u64 + block_len;
    let mut head = vec![0x1F, 0x43, 0xB6, 0x75];
    head.extend(size_vint(cluster_len));
    head.extend(time);
    head.extend(simple);
    head.extend_from_slice(&block_head);
    head
}

/// Frame times in seconds as the stream's microseconds: rounded, and made to rise (a
/// frame never shares or precedes the previous one's time; none before 0).
#[derive(Debug, Default)]
pub struct RisingTimes {
    last: Option<u64>,
}

impl RisingTimes {
    pub fn next(&mut self, seconds: f64) -> u64 {
        let t = (seconds.max(0.0) * 1e6).round() as u64;
        let t = match self.last {
            Some(l) if t <= l => l + 1,
            _ => t,
        };
        self.last = Some(t);
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_the_shortest_vint_and_times_rise() {
        assert_eq!(size_vint(0), vec![0x80]);
        assert_eq!(size_vint(126), vec![0xFE]);
        // 127 is all ones in one byte, reserved: two bytes.
        assert_eq!(size_vint(127), vec![0x40, 0x7F]);
        assert_eq!(size_vint(921_604).len(), 3);
        assert_eq!(uint(&[0xE7], 0), vec![0xE7, 0x81, 0x00]);
        assert_eq!(uint(&[0xE7], 850_000), vec![0xE7, 0x83, 0x0C, 0xF8, 0x50]);
        let mut t = RisingTimes::default();
        assert_eq!(
            [
                t.next(0.85),
                t.next(0.85),
                t.next(0.8),
                t.next(1.0),
                t.next(-1.0)
            ],
            [850_000, 850_001, 850_002, 1_000_000, 1_000_001]
        );
    }

    #[test]
    fn ffprobe_reads_the_frames_at_their_times() {
        let dir = std::env::temp_dir().join(format!("fm-mkv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.mkv");
        let mut bytes = header(4, 2);
        let times = [0.85, 0.89, 0.943, 1.5];
        let mut rising = RisingTimes::default();
        for (i, t) in times.iter().enumerate() {
            let rgba = vec![i as u8 * 60; 4 * 2 * 4];
            bytes.extend(frame_head(rising.next(*t), rgba.len()));
            bytes.extend(&rgba);
        }
        std::fs::write(&path, bytes).unwrap();
        let out = std::process::Command::new("ffprobe")
            .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
            .args(["stream=codec_name,pix_fmt,width,height:frame=pts_time"])
            .args(["-of", "default=nw=1"])
            .arg(&path)
            .output()
            .expect("ffprobe runs");
        let text = String::from_utf8_lossy(&out.stdout);
        let _ = std::fs::remove_dir_all(&dir);
        for want in ["codec_name=rawvideo", "pix_fmt=rgba", "width=4", "height=2"] {
            assert!(text.contains(want), "{want}: {text}");
        }
        let got: Vec<f64> = text
            .lines()
            .filter_map(|l| l.strip_prefix("pts_time="))
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(got.len(), times.len(), "{text}");
        for (g, w) in got.iter().zip(times) {
            assert!((g - w).abs() < 1e-6, "{got:?}");
        }
    }
}
