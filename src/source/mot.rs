//! MOTChallenge sequence folders: `seqinfo.ini` (`seqLength`, `frameRate`, `imWidth`,
//! `imHeight`, `imDir`, `imExt`), `det/det.txt`, and optionally the frames in `img1/`.
//! With images the frames are decoded from there; without, the sequence is detections-only:
//! `seqLength` frames of the declared size and no pixels.

use std::path::{Path, PathBuf};

use super::{SourceError, SourceInfo, shown};
use crate::core::FrameMeta;

/// The `seqinfo.ini` file name that marks a folder as a MOTChallenge sequence.
pub const SEQINFO: &str = "seqinfo.ini";

/// What `seqinfo.ini` declares.
#[derive(Debug, Clone, PartialEq)]
pub struct SeqInfo {
    /// `name` (informational; the sequence is named after its folder).
    pub name: Option<String>,
    pub seq_length: u64,
    pub frame_rate: Option<f64>,
    pub width: u32,
    pub height: u32,
    /// Image folder, relative to the sequence folder (`imDir`, default `img1`).
    pub im_dir: String,
}

/// True when `dir` holds a `seqinfo.ini`.
pub fn is_mot_sequence(dir: &Path) -> bool {
    dir.join(SEQINFO).is_file()
}

/// The folder's own detections, `det/det.txt`, when present.
pub fn own_detections(dir: &Path) -> Option<PathBuf> {
    Some(dir.join("det").join("det.txt")).filter(|p| p.is_file())
}

/// Reads `DIR/seqinfo.ini`; errors name the file and the key.
pub fn read_seqinfo(dir: &Path) -> Result<SeqInfo, SourceError> {
    let path = dir.join(SEQINFO);
    let text = std::fs::read_to_string(&path).map_err(|e| SourceError::Io {
        path: shown(&path),
        message: format!("cannot read: {e}"),
    })?;
    parse_seqinfo(&text).map_err(|message| SourceError::Input {
        path: shown(&path),
        message,
    })
}

/// Parses the INI text: `key=value` lines (keys case-insensitive), `[section]` headers and
/// `;`/`#` comments ignored.
pub fn parse_seqinfo(text: &str) -> Result<SeqInfo, String> {
    let mut values = std::collections::HashMap::new();
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with(['[', ';', '#']) {
            continue;
        }
        if let Some((k, v)) = line.split_once('=') {
            values.insert(k.trim().to_ascii_lowercase(), v.trim().to_string());
        }
    }
    fn number<T: std::str::FromStr>(
        values: &std::collections::HashMap<String, String>,
        key: &str,
    ) -> Result<Option<T>, String> {
        match values.get(&key.to_ascii_lowercase()) {
            None => Ok(None),
            Some(v) => v
                .parse::<T>()
                .map(Some)
                .map_err(|_| format!("`{key}` = `{v}` is not a valid number")),
        }
    }
    let need = |key: &str, v: Option<u64>| {
        v.filter(|v| *v > 0)
            .ok_or_else(|| format!("`{key}` is missing or not a positive integer"))
    };
    let seq_length = need("seqLength", number::<u64>(&values, "seqLength")?)?;
    let width = need("imWidth", number::<u64>(&values, "imWidth")?)?;
    let height = need("imHeight", number::<u64>(&values, "imHeight")?)?;
    let size = |key: &str, v: u64| u32::try_from(v).map_err(|_| format!("`{key}` is too large"));
    let frame_rate = number::<f64>(&values, "frameRate")?;
    if let Some(r) = frame_rate.filter(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(format!("`frameRate` = {r} is not a positive rate"));
    }
    Ok(SeqInfo {
        name: values.get("name").cloned(),
        seq_length,
        frame_rate,
        width: size("imWidth", width)?,
        height: size("imHeight", height)?,
        im_dir: values
            .get("imdir")
            .cloned()
            .unwrap_or_else(|| "img1".to_string()),
    })
}

/// The image folder of a MOTChallenge sequence, when it exists and holds images.
pub fn image_dir(dir: &Path, info: &SeqInfo) -> Option<PathBuf> {
    let img = dir.join(&info.im_dir);
    let has_images = std::fs::read_dir(&img).ok()?.any(|e| {
        e.ok()
            .is_some_and(|e| super::is_image(&e.path()) && !super::is_hidden(&e.path()))
    });
    has_images.then_some(img)
}

/// The frames of a detections-only sequence: `seqLength` of them, no pixels.
#[derive(Debug, Clone)]
pub struct BlankFrames {
    info: SourceInfo,
    next: u64,
}

impl BlankFrames {
    pub fn new(info: &SeqInfo) -> Self {
        Self {
            info: SourceInfo {
                width: info.width,
                height: info.height,
                frames: Some(info.seq_length),
                fps: info.frame_rate,
                stills: false,
            },
            next: 0,
        }
    }

    pub fn info(&self) -> &SourceInfo {
        &self.info
    }
}

impl Iterator for BlankFrames {
    type Item = FrameMeta;

    fn next(&mut self) -> Option<FrameMeta> {
        let len = self.info.frames.unwrap_or(0);
        if self.next >= len {
            return None;
        }
        let index = self.next;
        self.next += 1;
        Some(FrameMeta {
            index,
            width: self.info.width,
            height: self.info.height,
            timestamp: self.info.fps.map(|r| index as f64 / r),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_mot15_seqinfo() {
        let text = "[Sequence]\r\nname=ETH-Sunnyday\r\nimDir=img1\r\nframeRate=14\r\n\
                    seqLength=354\r\nimWidth=640\r\nimHeight=480\r\nimExt=.jpg\r\n";
        let info = parse_seqinfo(text).unwrap();
        assert_eq!(
            info,
            SeqInfo {
                name: Some("ETH-Sunnyday".into()),
                seq_length: 354,
                frame_rate: Some(14.0),
                width: 640,
                height: 480,
                im_dir: "img1".into(),
            }
        );
        let frames: Vec<FrameMeta> = BlankFrames::new(&info).collect();
        assert_eq!(frames.len(), 354);
        assert_eq!((frames[353].index, frames[0].width), (353, 640));
        assert_eq!(frames[14].timestamp, Some(1.0));
    }

    #[test]
    fn missing_or_bad_keys_are_named() {
        let err = parse_seqinfo("seqLength=10\nimWidth=5\n").unwrap_err();
        assert!(err.contains("imHeight"), "{err}");
        let err = parse_seqinfo("seqLength=ten\nimWidth=5\nimHeight=5\n").unwrap_err();
        assert!(err.contains("seqLength") && err.contains("ten"), "{err}");
        let err = parse_seqinfo("seqLength=3\nimWidth=5\nimHeight=5\nframeRate=0\n").unwrap_err();
        assert!(err.contains("frameRate"), "{err}");
        let ok = parse_seqinfo("SEQLENGTH=3\nimwidth=5\nimHeight=5\n").unwrap();
        assert_eq!(
            (ok.seq_length, ok.frame_rate, ok.im_dir.as_str()),
            (3, None, "img1")
        );
    }
}
