//! Durable stream state in `server.state_dir`: one JSON file per stream with its definition and
//! the sequence number and track id a restarted stream continues from.
//!
//! Every file is written whole to a temporary name, fsynced and renamed over the old one (then
//! the folder is fsynced), so a crash leaves the old or the new file, never a mix. Sequence
//! numbers and track ids are *reserved* in blocks: before a stream publishes a `seq` (or a track
//! id) at or beyond the saved mark, the mark moves a block ahead and is saved. A restarted stream
//! starts at the mark, so no number is ever used twice, at the cost of a skipped range that a
//! resuming subscriber is told about as a `gap`. A file that cannot be read is moved aside
//! (`NAME.json.corrupt`) with a log line and skipped, never retried in a crash loop.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Sequence numbers reserved per save (one fsync per this many messages of a stream).
pub const SEQ_BLOCK: u64 = 4096;
/// Track ids reserved per save.
pub const TRACK_ID_BLOCK: u64 = 1024;
pub const VERSION: u32 = 1;

/// What a stream's file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SavedStream {
    pub version: u32,
    pub id: String,
    /// The stream definition as created (its `POST /v1/streams` body, or the config's entry).
    pub definition: Value,
    /// Declared in the config (`[[streams]]`): the config's definition wins at start.
    pub declared: bool,
    /// Every `seq` the stream published is below this.
    pub next_seq: u64,
    /// Every track id the stream published is below this.
    pub next_track_id: u64,
}

/// The folder of stream files.
#[derive(Debug)]
pub struct StateDir {
    dir: PathBuf,
}

fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

impl StateDir {
    /// Opens (creating) `dir/streams/`.
    pub fn open(dir: &Path) -> std::io::Result<Self> {
        let dir = dir.join("streams");
        std::fs::create_dir_all(&dir)?;
        Ok(Self { dir })
    }

    /// Stream ids are 1-64 of `A-Z a-z 0-9 - _ .` (checked at creation), never a path.
    fn path(&self, id: &str) -> PathBuf {
        self.dir.join(format!("{id}.json"))
    }

    /// Writes a stream's file atomically and durably.
    pub fn save(&self, record: &SavedStream) -> std::io::Result<()> {
        let path = self.path(&record.id);
        let tmp = self.dir.join(format!(".{}.json.tmp", record.id));
        let bytes = serde_json::to_vec_pretty(record).map_err(std::io::Error::other)?;
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(&bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, &path)?;
        sync_dir(&self.dir)
    }

    /// Forgets a stream (deleted through the API).
    pub fn remove(&self, id: &str) -> std::io::Result<()> {
        match std::fs::remove_file(self.path(id)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
            _ => sync_dir(&self.dir),
        }
    }

    /// Every readable stream file, by id; unreadable ones are moved aside and logged.
    pub fn load_all(&self) -> Vec<SavedStream> {
        let mut out = Vec::new();
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return out;
        };
        let mut paths: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
            .filter(|p| {
                !p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with('.'))
            })
            .collect();
        paths.sort();
        for path in paths {
            let parsed = std::fs::read(&path)
                .map_err(|e| e.to_string())
                .and_then(|b| serde_json::from_slice::<SavedStream>(&b).map_err(|e| e.to_string()))
                .and_then(|s| {
                    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
                    if s.version != VERSION {
                        Err(format!(
                            "version {} (this build reads {VERSION})",
                            s.version
                        ))
                    } else if stem.as_deref() != Some(s.id.as_str()) {
                        Err(format!("it names stream `{}`", s.id))
                    } else {
                        Ok(s)
                    }
                });
            match parsed {
                Ok(s) => out.push(s),
                Err(e) => {
                    let aside = path.with_extension("json.corrupt");
                    let moved = std::fs::rename(&path, &aside).is_ok();
                    tracing::error!(
                        file = %path.display(),
                        error = %e,
                        moved_aside = moved,
                        "a stream state file cannot be read; the stream is not restored"
                    );
                }
            }
        }
        out
    }
}

/// A live stream's saved record: moves its reservations ahead as it publishes.
#[derive(Debug)]
pub struct Persisted {
    store: Arc<StateDir>,
    record: Mutex<SavedStream>,
}

impl Persisted {
    /// A record not saved yet ([`Self::save`] writes it).
    pub fn new(store: Arc<StateDir>, record: SavedStream) -> Self {
        Self {
            store,
            record: Mutex::new(record),
        }
    }

    /// Writes the record as it is now.
    pub fn save(&self) -> std::io::Result<()> {
        self.store
            .save(&self.record.lock().expect("state record lock"))
    }

    fn reserve(&self, pick: impl FnOnce(&mut SavedStream) -> bool) {
        let mut r = self.record.lock().expect("state record lock");
        if pick(&mut r)
            && let Err(e) = self.store.save(&r)
        {
            // The service keeps running; after a crash now, numbers could repeat.
            tracing::error!(stream = %r.id, error = %e, "cannot save the stream's state");
        }
    }

    /// Called before `seq` is published.
    pub fn reserve_seq(&self, seq: u64) {
        self.reserve(|r| {
            let grow = seq >= r.next_seq;
            if grow {
                r.next_seq = seq + SEQ_BLOCK;
            }
            grow
        });
    }

    /// Called before track id `id` is published.
    pub fn reserve_track_id(&self, id: u64) {
        self.reserve(|r| {
            let grow = id >= r.next_track_id;
            if grow {
                r.next_track_id = id + TRACK_ID_BLOCK;
            }
            grow
        });
    }

    pub fn remove(&self) {
        let r = self.record.lock().expect("state record lock");
        if let Err(e) = self.store.remove(&r.id) {
            tracing::error!(stream = %r.id, error = %e, "cannot remove the stream's state file");
        }
    }

    #[cfg(test)]
    fn snapshot(&self) -> SavedStream {
        self.record.lock().unwrap().clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(id: &str) -> SavedStream {
        SavedStream {
            version: VERSION,
            id: id.into(),
            definition: serde_json::json!({"id": id, "detector": "uavdet_ir"}),
            declared: false,
            next_seq: 1,
            next_track_id: 1,
        }
    }

    #[test]
    fn saved_streams_come_back_and_removed_ones_do_not() {
        let tmp = tempfile::tempdir().unwrap();
        let store = StateDir::open(tmp.path()).unwrap();
        store.save(&record("b")).unwrap();
        store.save(&record("a")).unwrap();
        let mut c = record("c");
        c.next_seq = 99;
        store.save(&c).unwrap();
        store.remove("b").unwrap();
        store.remove("never-saved").unwrap();
        let loaded = StateDir::open(tmp.path()).unwrap().load_all();
        assert_eq!(loaded, vec![record("a"), c]);
    }

    #[test]
    fn unreadable_files_are_moved_aside_once_and_skipped() {
        let tmp = tempfile::tempdir().unwrap();
        let store = StateDir::open(tmp.path()).unwrap();
        store.save(&record("good")).unwrap();
        let dir = tmp.path().join("streams");
        std::fs::write(dir.join("torn.json"), b"{\"version\": 1, \"id\": \"to").unwrap();
        let mut other = record("x");
        other.version = 7;
        std::fs::write(dir.join("future.json"), serde_json::to_vec(&other).unwrap()).unwrap();
        // A file whose name and id disagree is not trusted either.
        std::fs::write(
            dir.join("y.json"),
            serde_json::to_vec(&record("z")).unwrap(),
        )
        .unwrap();
        // A temporary file of a save cut short is ignored.
        std::fs::write(dir.join(".good.json.tmp"), b"{").unwrap();
        assert_eq!(store.load_all(), vec![record("good")]);
        for name in ["torn", "future", "y"] {
            assert!(dir.join(format!("{name}.json.corrupt")).exists(), "{name}");
        }
        assert_eq!(store.load_all(), vec![record("good")], "second start: same");
    }

    #[test]
    fn reservations_stay_ahead_of_every_published_number() {
        let tmp = tempfile::tempdir().unwrap();
        let store = Arc::new(StateDir::open(tmp.path()).unwrap());
        let p = Persisted::new(store.clone(), record("s"));
        p.save().unwrap();
        let on_disk = || store.load_all().pop().unwrap();
        assert_eq!(on_disk().next_seq, 1, "saved at creation");
        for seq in 1..=(SEQ_BLOCK + 5) {
            p.reserve_seq(seq);
            if seq < 3 || seq.abs_diff(SEQ_BLOCK) < 3 {
                assert!(
                    on_disk().next_seq > seq,
                    "seq {seq} published beyond the saved mark"
                );
            }
        }
        assert_eq!(p.snapshot().next_seq, SEQ_BLOCK + 1 + SEQ_BLOCK);
        p.reserve_track_id(3);
        assert_eq!(on_disk().next_track_id, 3 + TRACK_ID_BLOCK);
        p.reserve_track_id(2);
        assert_eq!(
            on_disk().next_track_id,
            3 + TRACK_ID_BLOCK,
            "never moves back"
        );
        p.remove();
        assert!(store.load_all().is_empty());
    }
}
