//! ROS 2 bags in MCAP (rosbag2's default storage since Iron): image topics
//! read as a stream of frames, and results written for Foxglove, rviz-based
//! tools and `ros2 bag play`.
//!
//! Reading is streaming: the file is read a block at a time and each
//! message is handed out as it is met, so memory does not grow with the
//! bag. Chunks compressed with zstd or lz4 (rosbag2's presets) are read.
//! A message that does not decode is reported and skipped; damage to the
//! MCAP structure itself ends the stream with an error.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader};
use vlp_core::Frame;

use crate::cdr::CdrError;
use crate::image::{ImageMsgError, frame_from_compressed_with, frame_from_image_with};
use crate::msg::{CompressedImage, Image, Message};

/// What went wrong with a bag.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file cannot be read or written.
    #[error("{}: {source}", file.display())]
    Io {
        /// The bag.
        file: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not an MCAP file, or a damaged one.
    #[error("{}: not a readable MCAP file: {message}", file.display())]
    Mcap {
        /// The bag.
        file: PathBuf,
        /// The MCAP library's message.
        message: String,
    },
    /// The topic is not in the bag.
    #[error("{}: no messages on `{topic}`; its image topics: {}", file.display(), if available.is_empty() { "none".to_owned() } else { available.join(", ") })]
    NoTopic {
        /// The bag.
        file: PathBuf,
        /// The topic asked for.
        topic: String,
        /// Image topics the bag has, with their types.
        available: Vec<String>,
    },
    /// The topic does not carry images.
    #[error("{}: `{topic}` carries {kind} in {encoding}, not sensor_msgs/msg/Image or CompressedImage in cdr", file.display())]
    NotImages {
        /// The bag.
        file: PathBuf,
        /// The topic.
        topic: String,
        /// Its schema name.
        kind: String,
        /// Its message encoding.
        encoding: String,
    },
    /// One message does not decode (the stream goes on).
    #[error("{}: `{topic}` message {index}: {source}", file.display())]
    Message {
        /// The bag.
        file: PathBuf,
        /// The topic.
        topic: String,
        /// The message's index on the topic (from 0).
        index: usize,
        /// The cause.
        source: CdrError,
    },
}

/// The payload of one image message.
#[derive(Debug, Clone, PartialEq)]
pub enum ImagePayload {
    /// `sensor_msgs/msg/Image`.
    Raw(Image),
    /// `sensor_msgs/msg/CompressedImage`.
    Compressed(CompressedImage),
}

/// One image message of a topic.
#[derive(Debug, Clone, PartialEq)]
pub struct BagImage {
    /// Its index on the topic, from 0.
    pub index: usize,
    /// Its time, seconds: the header's stamp, or the log time where the
    /// stamp is zero.
    pub stamp_s: f64,
    /// The bag's log time, nanoseconds.
    pub log_time_ns: u64,
    /// The message.
    pub payload: ImagePayload,
}

impl BagImage {
    /// The frame the message holds.
    pub fn decode(&self) -> Result<Frame, ImageMsgError> {
        self.decode_with(&vlp_io::ReadLimits::default())
    }

    /// The frame the message holds, within `limits` (a camera's size).
    pub fn decode_with(&self, limits: &vlp_io::ReadLimits) -> Result<Frame, ImageMsgError> {
        match &self.payload {
            ImagePayload::Raw(m) => frame_from_image_with(m, limits),
            ImagePayload::Compressed(m) => frame_from_compressed_with(m, limits),
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Raw,
    Compressed,
}

/// The image messages of one topic of a bag, in file order (rosbag2
/// writes them in receive order).
pub struct BagImages {
    file: PathBuf,
    /// Files still to read after this one (a rosbag2 folder split in parts).
    rest: std::vec::IntoIter<PathBuf>,
    input: File,
    reader: LinearReader,
    topic: String,
    schemas: HashMap<u16, String>,
    /// Channels of the topic asked for, and what they carry.
    channels: HashMap<u16, Kind>,
    /// Every channel's topic and type, for the error when the topic is
    /// missing.
    seen: BTreeSet<String>,
    next_index: usize,
    done: bool,
}

impl BagImages {
    /// Opens `bag` to read the images of `topic`: an MCAP file, or a
    /// rosbag2 folder (its `.mcap` files in name order, as `ros2 bag record`
    /// splits them).
    pub fn open(bag: &Path, topic: &str) -> Result<Self, BagError> {
        let io = |source| BagError::Io {
            file: bag.into(),
            source,
        };
        let mut files = if bag.is_dir() {
            let mut parts: Vec<PathBuf> = std::fs::read_dir(bag)
                .map_err(io)?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                .collect();
            parts.sort();
            if parts.is_empty() {
                return Err(BagError::Mcap {
                    file: bag.into(),
                    message: "a folder without .mcap files (a bag in another storage format?)".into(),
                });
            }
            parts.into_iter()
        } else {
            vec![bag.to_path_buf()].into_iter()
        };
        let Some(file) = files.next() else {
            return Err(io(std::io::ErrorKind::NotFound.into()));
        };
        let input = File::open(&file).map_err(|source| BagError::Io {
            file: file.clone(),
            source,
        })?;
        Ok(Self {
            file,
            rest: files,
            input,
            reader: LinearReader::new(),
            topic: topic.to_owned(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            seen: BTreeSet::new(),
            next_index: 0,
            done: false,
        })
    }

    fn mcap_error(&mut self, e: impl std::fmt::Display) -> Option<Result<BagImage, BagError>> {
        self.done = true;
        Some(Err(BagError::Mcap {
            file: self.file.clone(),
            message: e.to_string(),
        }))
    }
}

impl Iterator for BagImages {
    type Item = Result<BagImage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            let event = match self.reader.next_event() {
                None => {
                    if let Some(next) = self.rest.next() {
                        // The next part: its own schemas and channels.
                        match File::open(&next) {
                            Ok(f) => self.input = f,
                            Err(source) => {
                                self.done = true;
                                return Some(Err(BagError::Io { file: next, source }));
                            }
                        }
                        self.file = next;
                        self.reader = LinearReader::new();
                        self.schemas.clear();
                        self.channels.clear();
                        continue;
                    }
                    self.done = true;
                    if self.next_index == 0 {
                        return Some(Err(BagError::NoTopic {
                            file: self.file.clone(),
                            topic: self.topic.clone(),
                            available: self.seen.iter().cloned().collect(),
                        }));
                    }
                    return None;
                }
                Some(Err(e)) => return self.mcap_error(e),
                Some(Ok(event)) => event,
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(need) => {
                    let buf = self.reader.insert(need);
                    match self.input.read(buf) {
                        Ok(n) => self.reader.notify_read(n),
                        Err(source) => {
                            self.done = true;
                            return Some(Err(BagError::Io {
                                file: self.file.clone(),
                                source,
                            }));
                        }
                    }
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let record = match mcap::parse_record(opcode, data) {
                Ok(r) => r,
                Err(e) => return self.mcap_error(e),
            };
            match record {
                Record::Schema { header, .. } => {
                    self.schemas.insert(header.id, header.name);
                }
                Record::Channel(ch) => {
                    let kind = self.schemas.get(&ch.schema_id).cloned().unwrap_or_default();
                    let image = match kind.as_str() {
                        "sensor_msgs/msg/Image" | "sensor_msgs/Image" => Some(Kind::Raw),
                        "sensor_msgs/msg/CompressedImage" | "sensor_msgs/CompressedImage" => Some(Kind::Compressed),
                        _ => None,
                    };
                    if image.is_some() {
                        self.seen.insert(format!("{} ({kind})", ch.topic));
                    }
                    if ch.topic != self.topic {
                        continue;
                    }
                    match image {
                        Some(k) if ch.message_encoding == "cdr" => {
                            self.channels.insert(ch.id, k);
                        }
                        _ => {
                            self.done = true;
                            return Some(Err(BagError::NotImages {
                                file: self.file.clone(),
                                topic: ch.topic,
                                kind,
                                encoding: ch.message_encoding,
                            }));
                        }
                    }
                }
                Record::Message { header, data } => {
                    let Some(&kind) = self.channels.get(&header.channel_id) else {
                        continue;
                    };
                    let index = self.next_index;
                    self.next_index += 1;
                    let decoded = match kind {
                        Kind::Raw => Image::from_cdr(&data).map(|m| (m.header.stamp, ImagePayload::Raw(m))),
                        Kind::Compressed => {
                            CompressedImage::from_cdr(&data).map(|m| (m.header.stamp, ImagePayload::Compressed(m)))
                        }
                    };
                    return Some(match decoded {
                        Ok((stamp, payload)) => Ok(BagImage {
                            index,
                            stamp_s: if stamp.sec == 0 && stamp.nanosec == 0 {
                                header.log_time as f64 * 1e-9
                            } else {
                                stamp.as_secs()
                            },
                            log_time_ns: header.log_time,
                            payload,
                        }),
                        Err(source) => Err(BagError::Message {
                            file: self.file.clone(),
                            topic: self.topic.clone(),
                            index,
                            source,
                        }),
                    });
                }
                _ => {}
            }
        }
        None
    }
}

/// Writes messages to a new MCAP bag (ROS 2 profile, zstd chunks), each
/// topic's channel and schema added when first written.
pub struct BagWriter {
    file: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    channels: HashMap<String, u16>,
    sequence: u32,
}

impl BagWriter {
    /// Creates (or replaces) `file`.
    pub fn create(file: &Path) -> Result<Self, BagError> {
        let out = File::create(file).map_err(|source| BagError::Io {
            file: file.into(),
            source,
        })?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("vlp ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(out))
            .map_err(|e| BagError::Mcap {
                file: file.into(),
                message: e.to_string(),
            })?;
        Ok(Self {
            file: file.into(),
            writer: Some(writer),
            channels: HashMap::new(),
            sequence: 0,
        })
    }

    fn error(&self, e: impl std::fmt::Display) -> BagError {
        BagError::Mcap {
            file: self.file.clone(),
            message: e.to_string(),
        }
    }

    /// Writes `msg` on `topic` at `log_time_ns`.
    pub fn write<M: Message>(&mut self, topic: &str, log_time_ns: u64, msg: &M) -> Result<(), BagError> {
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.error("the bag is already finished"));
        };
        let channel = match self.channels.get(topic) {
            Some(&id) => id,
            None => {
                let added = writer
                    .add_schema(M::TYPE, "ros2msg", M::DEFINITION.as_bytes())
                    .and_then(|schema| writer.add_channel(schema, topic, "cdr", &BTreeMap::new()));
                match added {
                    Ok(id) => {
                        self.channels.insert(topic.to_owned(), id);
                        id
                    }
                    Err(e) => return Err(self.error(e)),
                }
            }
        };
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        let written = writer.write_to_known_channel(&header, &msg.to_cdr());
        written.map_err(|e| self.error(e))
    }

    /// Writes the index and summary and closes the file.
    pub fn finish(mut self) -> Result<(), BagError> {
        let Some(mut writer) = self.writer.take() else {
            return Ok(());
        };
        writer.finish().map_err(|e| self.error(e))?;
        let mut out = writer.into_inner();
        std::io::Write::flush(&mut out).map_err(|source| BagError::Io {
            file: self.file.clone(),
            source,
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::msg::{Header, Time};

    fn image(i: u8) -> Image {
        Image {
            header: Header {
                stamp: Time::from_secs(100.0 + f64::from(i) * 0.1),
                frame_id: "camera".into(),
            },
            height: 2,
            width: 2,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: 2,
            data: vec![i; 4],
        }
    }

    #[test]
    fn images_written_are_read_back_in_order_and_other_topics_are_skipped() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let mut w = BagWriter::create(&path).unwrap();
        for i in 0..5 {
            w.write("/cam/image_raw", 1_000 + u64::from(i), &image(i)).unwrap();
            w.write("/other", 1_000, &crate::msg::StringMsg { data: "x".into() })
                .unwrap();
        }
        w.finish().unwrap();
        let read: Vec<BagImage> = BagImages::open(&path, "/cam/image_raw")
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(read.len(), 5);
        for (i, m) in read.iter().enumerate() {
            assert_eq!(m.index, i);
            assert_eq!(m.payload, ImagePayload::Raw(image(i as u8)));
            assert!((m.stamp_s - (100.0 + i as f64 * 0.1)).abs() < 1e-9);
            let Frame::Gray8(f) = m.decode().unwrap() else { panic!() };
            assert_eq!(f.as_slice(), &[i as u8; 4]);
        }
    }

    #[test]
    fn a_missing_topic_lists_the_image_topics() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let mut w = BagWriter::create(&path).unwrap();
        w.write("/cam/image_raw", 1, &image(0)).unwrap();
        w.write("/chatter", 1, &crate::msg::StringMsg::default()).unwrap();
        w.finish().unwrap();
        let e = BagImages::open(&path, "/camera").unwrap().next().unwrap().unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("/cam/image_raw (sensor_msgs/msg/Image)") && !text.contains("chatter"),
            "{text}"
        );
        let e = BagImages::open(&path, "/chatter").unwrap().next().unwrap().unwrap_err();
        assert!(matches!(e, BagError::NotImages { .. }), "{e}");
    }

    #[test]
    fn a_file_that_is_not_mcap_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frames.png");
        std::fs::write(&path, b"\x89PNG\r\n\x1a\nnot a bag").unwrap();
        let e = BagImages::open(&path, "/cam").unwrap().next().unwrap().unwrap_err();
        assert!(
            e.to_string().contains("frames.png") && matches!(e, BagError::Mcap { .. }),
            "{e}"
        );
        assert!(BagImages::open(&dir.path().join("none.mcap"), "/cam").is_err());
    }
}
