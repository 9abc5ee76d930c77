//! rosbag2 MCAP bags: reading them safely, writing them as rosbag2 does.
//!
//! A bag is a rosbag2 directory (`metadata.yaml` naming its `.mcap`
//! files) or a bare `.mcap` file. Reading goes through `mcap`'s streaming
//! reader with every chunk's CRC checked *before* its messages are
//! decoded and a cap on record sizes: mcap 0.26 can otherwise allocate
//! without bound on a damaged compressed chunk and abort the process.
//! A damaged or truncated bag yields every message before the damage, then
//! one error naming the file and how many messages were read.
//!
//! Writing: profile `ros2`, schemas `ros2msg` (the full text with every
//! nested type), messages `cdr`, zstd-compressed chunks; a `.mcap` path
//! gives a bare file, any other path a rosbag2 directory with its
//! `metadata.yaml`. Outputs appear only when complete (temporary, then
//! rename).

use crate::msg::{self, RosMessage};
use mcap::sans_io::LinearReaderOptions;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};

/// Largest record read (a 10^6-beam LaserScan is 8 MB; chunks are far
/// smaller than this unless damaged).
pub const RECORD_LIMIT: usize = 256 << 20;

/// Why a bag could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error(
        "{path}: no such bag (expected a rosbag2 directory with metadata.yaml, or a .mcap file)"
    )]
    Missing { path: PathBuf },
    #[error("{path}: {reason}")]
    Metadata { path: PathBuf, reason: String },
    #[error("{path}: cannot read it: {reason}")]
    Io { path: PathBuf, reason: String },
    #[error("{path}: damaged after {messages} messages: {reason}")]
    Damaged {
        path: PathBuf,
        messages: usize,
        reason: String,
    },
    #[error("{path}: message {index} on {topic}: {reason}")]
    Message {
        path: PathBuf,
        index: usize,
        topic: String,
        reason: String,
    },
    #[error("{path}: cannot write the bag: {reason}")]
    Write { path: PathBuf, reason: String },
    #[error("--out {out}: the folder {dir} does not exist")]
    OutputFolder { out: PathBuf, dir: PathBuf },
}

/// One message of a bag, its CDR bytes undecoded.
#[derive(Debug, Clone)]
pub struct BagMessage {
    /// The file it came from.
    pub file: PathBuf,
    /// Messages read before it, over the whole bag.
    pub index: usize,
    pub topic: String,
    /// Schema name (`sensor_msgs/msg/LaserScan`), empty when none.
    pub schema: String,
    pub message_encoding: String,
    /// Nanoseconds since the epoch.
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

impl BagMessage {
    /// The message decoded as `T`, after checking its type and encoding.
    pub fn decode<T: RosMessage>(&self) -> Result<T, BagError> {
        let err = |reason: String| BagError::Message {
            path: self.file.clone(),
            index: self.index,
            topic: self.topic.clone(),
            reason,
        };
        if self.message_encoding != "cdr" {
            return Err(err(format!(
                "message encoding {:?}: only cdr is read",
                self.message_encoding
            )));
        }
        if self.schema != T::type_name() {
            return Err(err(format!(
                "type {:?}, expected {}",
                self.schema,
                T::type_name()
            )));
        }
        msg::decode(&self.data).map_err(|e| err(e.to_string()))
    }
}

/// The `.mcap` files of a bag, in order.
pub fn bag_files(path: &Path) -> Result<Vec<PathBuf>, BagError> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    if !path.is_dir() {
        return Err(BagError::Missing {
            path: path.to_path_buf(),
        });
    }
    let metadata = path.join("metadata.yaml");
    let meta_err = |reason: String| BagError::Metadata {
        path: metadata.clone(),
        reason,
    };
    if metadata.is_file() {
        let text = std::fs::read_to_string(&metadata).map_err(|e| meta_err(e.to_string()))?;
        let storage = yaml_scalar(&text, "storage_identifier");
        if let Some(storage) = storage.as_deref() {
            if storage != "mcap" {
                return Err(meta_err(format!(
                    "storage {storage:?}: only MCAP bags are read (convert with `ros2 bag convert`)"
                )));
            }
        }
        let names = yaml_list(&text, "relative_file_paths");
        if names.is_empty() {
            return Err(meta_err(
                "no relative_file_paths: which files hold the messages?".into(),
            ));
        }
        // A bag's files live in its folder: an entry that is absolute or
        // climbs out with `..` (a crafted or hand-edited metadata.yaml)
        // would make us read some other file.
        if let Some(outside) = names.iter().find(|n| {
            Path::new(n).components().any(|c| {
                !matches!(
                    c,
                    std::path::Component::Normal(_) | std::path::Component::CurDir
                )
            })
        }) {
            return Err(meta_err(format!(
                "relative_file_paths lists {outside:?}, which is not a file inside the bag folder"
            )));
        }
        let files: Vec<PathBuf> = names.iter().map(|n| path.join(n)).collect();
        if let Some(missing) = files.iter().find(|f| !f.is_file()) {
            return Err(meta_err(format!(
                "it lists {} but that file does not exist",
                missing.display()
            )));
        }
        if let Some(other) = files
            .iter()
            .find(|f| f.extension().and_then(|e| e.to_str()) != Some("mcap"))
        {
            return Err(meta_err(format!(
                "{}: only .mcap files are read",
                other.display()
            )));
        }
        return Ok(files);
    }
    // No metadata: the folder's .mcap files in name order.
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| BagError::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("mcap") && p.is_file())
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(BagError::Metadata {
            path: path.to_path_buf(),
            reason: "neither metadata.yaml nor any .mcap file here".into(),
        });
    }
    Ok(files)
}

/// `key: value` anywhere in a YAML text (rosbag2's metadata is simple).
fn yaml_scalar(text: &str, key: &str) -> Option<String> {
    text.lines().find_map(|line| {
        let rest = line.trim_start().strip_prefix(key)?.strip_prefix(':')?;
        Some(
            rest.trim()
                .trim_matches(|c| c == '"' || c == '\'')
                .to_string(),
        )
    })
}

/// The `- item` lines under `key:`, or the items of a flow list
/// `key: [a, 'b']` on the key's line.
fn yaml_list(text: &str, key: &str) -> Vec<String> {
    let unquote = |item: &str| {
        item.trim()
            .trim_matches(|c| c == '"' || c == '\'')
            .to_string()
    };
    let flow = text.lines().find_map(|l| {
        let rest = l.trim_start().strip_prefix(key)?.strip_prefix(':')?.trim();
        rest.strip_prefix('[')?
            .strip_suffix(']')
            .map(str::to_string)
    });
    if let Some(items) = flow {
        return items
            .split(',')
            .map(unquote)
            .filter(|i| !i.is_empty())
            .collect();
    }
    let mut lines = text.lines();
    let Some(header) = lines.by_ref().find(|l| {
        l.trim_start()
            .strip_prefix(key)
            .is_some_and(|r| r.trim() == ":")
    }) else {
        return Vec::new();
    };
    let indent = header.len() - header.trim_start().len();
    let mut items = Vec::new();
    for line in lines {
        let trimmed = line.trim_start();
        let this_indent = line.len() - trimmed.len();
        if let Some(item) = trimmed.strip_prefix("- ") {
            if this_indent >= indent {
                items.push(
                    item.trim()
                        .trim_matches(|c| c == '"' || c == '\'')
                        .to_string(),
                );
                continue;
            }
        }
        if trimmed.is_empty() {
            continue;
        }
        break;
    }
    items
}

/// Every message of a bag in file order, safely.
pub struct BagReader {
    files: std::vec::IntoIter<PathBuf>,
    current: Option<(PathBuf, mcap::io::MessageReader<BufReader<File>>)>,
    read: usize,
    failed: bool,
}

impl BagReader {
    /// Opens a bag (a directory or a `.mcap` file).
    pub fn open(path: &Path) -> Result<Self, BagError> {
        let files = bag_files(path)?;
        Ok(Self {
            files: files.into_iter(),
            current: None,
            read: 0,
            failed: false,
        })
    }

    fn open_next(&mut self) -> Result<bool, BagError> {
        let Some(file) = self.files.next() else {
            return Ok(false);
        };
        let f = File::open(&file).map_err(|e| BagError::Io {
            path: file.clone(),
            reason: e.to_string(),
        })?;
        let options = LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LIMIT);
        let reader = mcap::io::MessageReader::new_with_options(BufReader::new(f), options);
        self.current = Some((file, reader));
        Ok(true)
    }
}

impl Iterator for BagReader {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        loop {
            if self.current.is_none() {
                match self.open_next() {
                    Ok(true) => {}
                    Ok(false) => return None,
                    Err(e) => {
                        self.failed = true;
                        return Some(Err(e));
                    }
                }
            }
            let (file, reader) = self.current.as_mut().expect("opened above");
            match reader.next() {
                None => {
                    self.current = None;
                }
                Some(Ok(m)) => {
                    let index = self.read;
                    self.read += 1;
                    let schema = m
                        .channel
                        .schema
                        .as_ref()
                        .map(|s| s.name.clone())
                        .unwrap_or_default();
                    return Some(Ok(BagMessage {
                        file: file.clone(),
                        index,
                        topic: m.channel.topic.clone(),
                        schema,
                        message_encoding: m.channel.message_encoding.clone(),
                        log_time: m.log_time,
                        publish_time: m.publish_time,
                        data: m.data.into_owned(),
                    }));
                }
                Some(Err(e)) => {
                    self.failed = true;
                    return Some(Err(BagError::Damaged {
                        path: file.clone(),
                        messages: self.read,
                        reason: e.to_string(),
                    }));
                }
            }
        }
    }
}

/// Bags being written (their staging paths), for signal handlers.
static PENDING_BAGS: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn pending() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    PENDING_BAGS.lock().unwrap_or_else(|e| e.into_inner())
}

/// Removes every bag still being written (for signal handlers of
/// binaries: call it, then exit); returns how many.
pub fn remove_pending_bags() -> usize {
    let staged = std::mem::take(&mut *pending());
    staged
        .iter()
        .filter(|p| {
            if p.is_dir() {
                std::fs::remove_dir_all(p).is_ok()
            } else {
                std::fs::remove_file(p).is_ok()
            }
        })
        .count()
}

/// Whether `dir` is a bag directory `BagWriter` may replace: it holds
/// only `metadata.yaml` and `.mcap` files (no subfolders, nothing else).
fn is_replaceable_bag(dir: &Path) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    let mut has_metadata = false;
    for entry in entries {
        let Ok(entry) = entry else { return false };
        let path = entry.path();
        if !path.is_file() {
            return false;
        }
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name == "metadata.yaml" {
            has_metadata = true;
        } else if !name.ends_with(".mcap") {
            return false;
        }
    }
    has_metadata
}

/// How a bag is laid out on disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BagLayout {
    /// One `.mcap` file.
    Bare,
    /// A rosbag2 directory: `metadata.yaml` and `<name>_0.mcap`.
    Directory,
}

impl BagLayout {
    /// `.mcap` paths are bare files, anything else a directory.
    pub fn for_path(path: &Path) -> Self {
        if path.extension().and_then(|e| e.to_str()) == Some("mcap") {
            Self::Bare
        } else {
            Self::Directory
        }
    }
}

struct TopicInfo {
    channel: u16,
    type_name: String,
    count: u64,
}

/// Writes a rosbag2 MCAP bag; nothing appears at the path until
/// [`BagWriter::finish`].
pub struct BagWriter {
    out: PathBuf,
    layout: BagLayout,
    /// Temporary file (bare) or directory (bag folder).
    staging: PathBuf,
    mcap_name: String,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    schemas: BTreeMap<String, u16>,
    topics: BTreeMap<String, TopicInfo>,
    sequence: u32,
    first_time: Option<u64>,
    last_time: u64,
    messages: u64,
}

impl BagWriter {
    /// Starts a bag at `out` (bare `.mcap` or a directory, [`BagLayout::for_path`]).
    pub fn create(out: &Path) -> Result<Self, BagError> {
        let layout = BagLayout::for_path(out);
        let err = |reason: String| BagError::Write {
            path: out.to_path_buf(),
            reason,
        };
        if let Some(dir) = frog_eval::io::missing_output_folder(out) {
            return Err(BagError::OutputFolder {
                out: out.to_path_buf(),
                dir,
            });
        }
        let parent = out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let name = out
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| err("the path has no file name".into()))?
            .to_string();
        if layout == BagLayout::Directory && out.is_file() {
            return Err(err(
                "a file is in the way (a path without .mcap names a bag directory)".into(),
            ));
        }
        if layout == BagLayout::Directory && out.is_dir() && !is_replaceable_bag(out) {
            return Err(err(
                "a directory is there that is not a rosbag2 MCAP bag (only metadata.yaml and .mcap files may be replaced); choose a new name".into(),
            ));
        }
        if layout == BagLayout::Bare && out.is_dir() {
            return Err(err("it is a directory".into()));
        }
        let staging = parent.join(format!(".{name}.tmp{}", std::process::id()));
        let cleanup = |e: String| {
            let _ = std::fs::remove_file(&staging);
            let _ = std::fs::remove_dir_all(&staging);
            pending().retain(|p| p != &staging);
            err(e)
        };
        pending().push(staging.clone());
        let (mcap_path, mcap_name) = match layout {
            BagLayout::Bare => (staging.clone(), name.clone()),
            BagLayout::Directory => {
                let _ = std::fs::remove_dir_all(&staging);
                std::fs::create_dir(&staging).map_err(|e| cleanup(e.to_string()))?;
                let file = format!("{name}_0.mcap");
                (staging.join(&file), file)
            }
        };
        let file = File::create(&mcap_path).map_err(|e| cleanup(e.to_string()))?;
        let options = mcap::WriteOptions::new()
            .profile("ros2")
            .library("frog-ros")
            .compression(Some(mcap::Compression::Zstd));
        let writer = options
            .create(BufWriter::new(file))
            .map_err(|e| cleanup(e.to_string()))?;
        Ok(Self {
            out: out.to_path_buf(),
            layout,
            staging,
            mcap_name,
            writer: Some(writer),
            schemas: BTreeMap::new(),
            topics: BTreeMap::new(),
            sequence: 0,
            first_time: None,
            last_time: 0,
            messages: 0,
        })
    }

    fn error(&self, reason: impl ToString) -> BagError {
        BagError::Write {
            path: self.out.clone(),
            reason: reason.to_string(),
        }
    }

    /// Appends `message` on `topic` at `log_time` (ns since the epoch).
    pub fn write<T: RosMessage>(
        &mut self,
        topic: &str,
        log_time: u64,
        message: &T,
    ) -> Result<(), BagError> {
        self.write_raw(
            topic,
            &T::type_name(),
            &T::schema(),
            log_time,
            &msg::encode(message),
        )
    }

    /// Appends CDR bytes (with encapsulation header) of type `type_name`.
    pub fn write_raw(
        &mut self,
        topic: &str,
        type_name: &str,
        schema: &str,
        log_time: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let writer = self.writer.as_mut().expect("not finished");
        let channel = match self.topics.get_mut(topic) {
            Some(info) if info.type_name == type_name => {
                info.count += 1;
                info.channel
            }
            Some(info) => {
                let msg = format!(
                    "topic {topic} carries {} and cannot also carry {type_name}",
                    info.type_name
                );
                return Err(self.error(msg));
            }
            None => {
                let schema_id = match self.schemas.get(type_name) {
                    Some(&id) => id,
                    None => {
                        let id = writer
                            .add_schema(type_name, "ros2msg", schema.as_bytes())
                            .map_err(|e| BagError::Write {
                                path: self.out.clone(),
                                reason: e.to_string(),
                            })?;
                        self.schemas.insert(type_name.to_string(), id);
                        id
                    }
                };
                let mut metadata = BTreeMap::new();
                metadata.insert("offered_qos_profiles".to_string(), String::new());
                let id = writer
                    .add_channel(schema_id, topic, "cdr", &metadata)
                    .map_err(|e| BagError::Write {
                        path: self.out.clone(),
                        reason: e.to_string(),
                    })?;
                self.topics.insert(
                    topic.to_string(),
                    TopicInfo {
                        channel: id,
                        type_name: type_name.to_string(),
                        count: 1,
                    },
                );
                id
            }
        };
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        writer
            .write_to_known_channel(&header, data)
            .map_err(|e| BagError::Write {
                path: self.out.clone(),
                reason: e.to_string(),
            })?;
        self.first_time = Some(self.first_time.map_or(log_time, |t| t.min(log_time)));
        self.last_time = self.last_time.max(log_time);
        self.messages += 1;
        Ok(())
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Completes the bag and moves it into place (on any error, nothing
    /// is left behind and an older bag at the path is kept).
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        let writer = self.writer.take().expect("finish once");
        let result = self.complete(writer);
        if result.is_err() {
            self.remove_staging();
        }
        pending().retain(|p| p != &self.staging);
        result.map(|()| self.out.clone())
    }

    fn complete(&self, mut writer: mcap::Writer<BufWriter<File>>) -> Result<(), BagError> {
        writer.finish().map_err(|e| self.error(e))?;
        let mut inner = writer.into_inner();
        use std::io::Write;
        inner.flush().map_err(|e| self.error(e))?;
        let file = inner.into_inner().map_err(|e| self.error(e.error()))?;
        file.sync_all().map_err(|e| self.error(e))?;
        drop(file);
        if self.layout == BagLayout::Directory {
            let yaml = self.metadata_yaml();
            std::fs::write(self.staging.join("metadata.yaml"), yaml).map_err(|e| self.error(e))?;
            if self.out.is_dir() {
                // Replace an older bag of the same name: moved aside first,
                // removed only once the new one is in place.
                if !is_replaceable_bag(&self.out) {
                    return Err(self.error("a directory that is not a bag appeared there"));
                }
                let aside = self.staging.with_extension("old");
                std::fs::rename(&self.out, &aside).map_err(|e| self.error(e))?;
                if let Err(e) = std::fs::rename(&self.staging, &self.out) {
                    let _ = std::fs::rename(&aside, &self.out);
                    return Err(self.error(e));
                }
                let _ = std::fs::remove_dir_all(&aside);
                return Ok(());
            }
        }
        std::fs::rename(&self.staging, &self.out).map_err(|e| self.error(e))
    }

    fn remove_staging(&self) {
        match self.layout {
            BagLayout::Bare => {
                let _ = std::fs::remove_file(&self.staging);
            }
            BagLayout::Directory => {
                let _ = std::fs::remove_dir_all(&self.staging);
            }
        }
    }

    /// rosbag2's `metadata.yaml` (version 5) for this bag.
    fn metadata_yaml(&self) -> String {
        let start = self.first_time.unwrap_or(0);
        let duration = self.last_time.saturating_sub(start);
        let mut y = String::new();
        y.push_str("rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n");
        y.push_str(&format!("  duration:\n    nanoseconds: {duration}\n"));
        y.push_str(&format!(
            "  starting_time:\n    nanoseconds_since_epoch: {start}\n"
        ));
        y.push_str(&format!("  message_count: {}\n", self.messages));
        y.push_str("  topics_with_message_count:\n");
        for (topic, info) in &self.topics {
            y.push_str(&format!(
                "    - topic_metadata:\n        name: {topic}\n        type: {}\n        serialization_format: cdr\n        offered_qos_profiles: \"\"\n      message_count: {}\n",
                info.type_name, info.count
            ));
        }
        y.push_str("  compression_format: \"\"\n  compression_mode: \"\"\n");
        y.push_str(&format!(
            "  relative_file_paths:\n    - {}\n",
            self.mcap_name
        ));
        y.push_str(&format!(
            "  files:\n    - path: {}\n      starting_time:\n        nanoseconds_since_epoch: {start}\n      duration:\n        nanoseconds: {duration}\n      message_count: {}\n",
            self.mcap_name, self.messages
        ));
        y
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        // Not finished (an error or a panic): leave nothing behind.
        if self.writer.take().is_some() {
            self.remove_staging();
            pending().retain(|p| p != &self.staging);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_list_reads_rosbag2_metadata() {
        let text = "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n  relative_file_paths:\n    - a_0.mcap\n    - 'a_1.mcap'\n  files:\n    - path: a_0.mcap\n";
        assert_eq!(
            yaml_list(text, "relative_file_paths"),
            vec!["a_0.mcap", "a_1.mcap"]
        );
        assert_eq!(
            yaml_scalar(text, "storage_identifier").as_deref(),
            Some("mcap")
        );
        assert!(yaml_list(text, "nothing").is_empty());
        let flow =
            "rosbag2_bagfile_information:\n  relative_file_paths: [a_0.mcap, \"a_1.mcap\"]\n";
        assert_eq!(
            yaml_list(flow, "relative_file_paths"),
            vec!["a_0.mcap", "a_1.mcap"]
        );
        assert!(yaml_list("relative_file_paths: []\n", "relative_file_paths").is_empty());
    }

    #[test]
    fn metadata_naming_files_outside_the_bag_is_refused() {
        let dir = std::env::temp_dir().join(format!("frog-bag-escape-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("bag")).unwrap();
        std::fs::write(dir.join("outside.mcap"), b"").unwrap();
        std::fs::write(dir.join("bag").join("inside.mcap"), b"").unwrap();
        let outside = dir.join("outside.mcap").display().to_string();
        for entry in ["../outside.mcap", outside.as_str(), "./../outside.mcap"] {
            std::fs::write(
                dir.join("bag").join("metadata.yaml"),
                format!("rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths:\n    - {entry}\n"),
            )
            .unwrap();
            let err = bag_files(&dir.join("bag")).unwrap_err().to_string();
            assert!(
                err.contains("not a file inside the bag folder"),
                "{entry}: {err}"
            );
        }
        std::fs::write(
            dir.join("bag").join("metadata.yaml"),
            "rosbag2_bagfile_information:\n  storage_identifier: mcap\n  relative_file_paths: [./inside.mcap]\n",
        )
        .unwrap();
        assert_eq!(
            bag_files(&dir.join("bag")).unwrap(),
            vec![dir.join("bag").join("./inside.mcap")]
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
