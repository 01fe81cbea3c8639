//! `ros2`: a ROS 2 bag in MCAP storage, read as one [`Table`] per topic.
//!
//! A ROS 2 robot records its topics with `ros2 bag record -s mcap`: an MCAP file of the
//! `ros2` profile whose channels carry CDR-encoded messages (message encoding `cdr`)
//! described by `ros2msg` (or `ros2idl`) schemas. The bag is read with gyrostar's own
//! reader ([`LogFile`], strict: lengths and CRCs checked before anything is trusted), and
//! each message body is decoded from CDR by the `cdr` crate, which reads the 4-byte
//! encapsulation header (CDR_BE or CDR_LE) and aligns every field from the end of it, into
//! structs that mirror the ROS 2 definitions field by field ([`SUPPORTED_TYPES`]). No ROS
//! install is needed. A sqlite3 (`.db3`) bag is converted first (docs/import-ros2.md).
//!
//! A topic's table has one row per message in log-time order. Its columns are named by
//! the ROS field path (`angular_velocity.x`, `orientation_covariance.4`,
//! `pose.pose.orientation.w`); `header.frame_id` and `child_frame_id` are text and not
//! columns. Three columns are times, exact through [`Table::times_ns`]: `log_time` and
//! `publish_time` (the MCAP times, unit ns) and `header.stamp` (`sec·10⁹ + nanosec`, unit
//! s; its [`Table::numbers`] are seconds).

use std::path::{Path, PathBuf};

use serde::de::{DeserializeOwned, Deserializer, SeqAccess, Visitor};
use serde::ser::{SerializeTuple, Serializer};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::import::table::{Source, Table, TimeUnit};
use crate::io::reader::{LogFile, RawMessage};

/// The message types a topic may have, as its schema names them.
pub const SUPPORTED_TYPES: [&str; 7] = [
    Imu::TYPE,
    QuaternionStamped::TYPE,
    PoseStamped::TYPE,
    Vector3Stamped::TYPE,
    TwistStamped::TYPE,
    Odometry::TYPE,
    NavSatFix::TYPE,
];

/// The MCAP log time of the message (ns since 1970), column unit ns.
pub const LOG_TIME: &str = "log_time";
/// The MCAP publish time of the message (ns since 1970), column unit ns.
pub const PUBLISH_TIME: &str = "publish_time";
/// The message's `header.stamp`, column unit s.
pub const HEADER_STAMP: &str = "header.stamp";
/// The time columns every topic has, before its numeric ones.
pub const TIME_COLUMNS: [&str; 3] = [LOG_TIME, PUBLISH_TIME, HEADER_STAMP];

/// One topic of a bag, as its channel records declare it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    pub topic: String,
    /// The schema name, the ROS message type (`sensor_msgs/msg/Imu`); empty without one.
    pub message_type: String,
    /// The schema encoding (`ros2msg`, `ros2idl`).
    pub schema_encoding: String,
    /// The message encoding (`cdr`).
    pub message_encoding: String,
    /// Messages on the topic, from the summary's statistics (or counted).
    pub messages: Option<u64>,
}

impl std::fmt::Display for TopicInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kind = if self.message_type.is_empty() {
            "no schema"
        } else {
            &self.message_type
        };
        match self.messages {
            Some(n) => write!(f, "{} ({kind}, {n} messages)", self.topic),
            None => write!(f, "{} ({kind})", self.topic),
        }
    }
}

/// `/imu (sensor_msgs/msg/Imu, 400 messages), /attitude (…)`: a bag's topics for an
/// error or a listing; `no topics` when there are none.
pub fn describe_topics(topics: &[TopicInfo]) -> String {
    if topics.is_empty() {
        return "no topics".into();
    }
    let listed: Vec<String> = topics.iter().map(ToString::to_string).collect();
    listed.join(", ")
}

/// The topics of the bag at `path` (an `.mcap` file or a bag directory holding one), with
/// their types, in topic order.
pub fn bag_topics(path: &Path) -> Result<Vec<TopicInfo>> {
    Ok(Ros2Source::open(path)?.topics)
}

/// A ROS 2 bag in MCAP storage, opened and its structure checked.
pub struct Ros2Source {
    log: LogFile,
    topics: Vec<TopicInfo>,
}

impl Ros2Source {
    /// Opens the bag at `path`: an `.mcap` file, or the directory `ros2 bag record` (or
    /// rosbags) writes, holding `metadata.yaml` and one `.mcap` file.
    pub fn open(path: &Path) -> Result<Ros2Source> {
        let file = mcap_in(path)?;
        let log = LogFile::open(&file)?;
        let topics = list_topics(&log)?;
        Ok(Ros2Source { log, topics })
    }

    /// The MCAP file read.
    pub fn path(&self) -> &Path {
        self.log.path()
    }

    /// The bag's topics and their types, in topic order.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// The table of `topic`, with the time columns and the numeric columns `columns`
    /// (all of them when `columns` is empty). A topic the bag lacks, a type not in
    /// [`SUPPORTED_TYPES`], a column the type lacks, and a message that does not decode
    /// are errors naming the bag and topic.
    pub fn read_topic(&self, topic: &str, columns: &[String]) -> Result<Ros2Table> {
        let origin = format!("{} topic {topic}", self.path().display());
        let Some(info) = self.topics.iter().find(|t| t.topic == topic) else {
            return Err(Error::Import {
                origin: self.path().display().to_string(),
                reason: format!(
                    "no topic {topic}; the bag's topics: {}",
                    describe_topics(&self.topics)
                ),
            });
        };
        if info.message_encoding != "cdr" {
            return Err(Error::Import {
                origin,
                reason: format!(
                    "message encoding `{}`, not `cdr`: not a ROS 2 topic",
                    info.message_encoding
                ),
            });
        }
        if !matches!(info.schema_encoding.as_str(), "ros2msg" | "ros2idl") {
            return Err(Error::Import {
                origin,
                reason: format!(
                    "schema encoding `{}`, not `ros2msg` or `ros2idl`: not a ROS 2 topic",
                    info.schema_encoding
                ),
            });
        }
        let read = Reading {
            log: &self.log,
            topic,
            origin: &origin,
            columns,
        };
        match info.message_type.as_str() {
            Imu::TYPE => read.messages::<Imu>(),
            QuaternionStamped::TYPE => read.messages::<QuaternionStamped>(),
            PoseStamped::TYPE => read.messages::<PoseStamped>(),
            Vector3Stamped::TYPE => read.messages::<Vector3Stamped>(),
            TwistStamped::TYPE => read.messages::<TwistStamped>(),
            Odometry::TYPE => read.messages::<Odometry>(),
            NavSatFix::TYPE => read.messages::<NavSatFix>(),
            other => Err(Error::Import {
                origin,
                reason: format!(
                    "type `{other}` is not supported; supported: {}",
                    SUPPORTED_TYPES.join(", ")
                ),
            }),
        }
    }
}

impl Source for Ros2Source {
    fn describe(&self) -> String {
        format!("ros2 {}", self.path().display())
    }

    fn table(&mut self, locator: Option<&str>, columns: &[String]) -> Result<Box<dyn Table>> {
        let Some(topic) = locator else {
            return Err(Error::Import {
                origin: self.path().display().to_string(),
                reason: format!(
                    "a ros2 stream needs \"topic\"; the bag's topics: {}",
                    describe_topics(&self.topics)
                ),
            });
        };
        Ok(Box::new(self.read_topic(topic, columns)?))
    }
}

/// The MCAP file of `path`: itself, or the one `.mcap` file of a bag directory.
fn mcap_in(path: &Path) -> Result<PathBuf> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let entries = std::fs::read_dir(path).map_err(|e| Error::io(path, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let file = entry.map_err(|e| Error::io(path, e))?.path();
        if file.extension().is_some_and(|x| x == "mcap") {
            files.push(file);
        }
    }
    files.sort();
    match files.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(Error::Import {
            origin: path.display().to_string(),
            reason: "a bag directory without an .mcap file (a .db3 bag is converted first: docs/import-ros2.md)".into(),
        }),
        _ => Err(Error::Import {
            origin: path.display().to_string(),
            reason: format!(
                "a bag split into {} .mcap files; name the one to read",
                files.len()
            ),
        }),
    }
}

/// The topics of `log` from its summary's channels (or, without a summary, from its
/// messages), in topic order; channels of one topic and type merged.
fn list_topics(log: &LogFile) -> Result<Vec<TopicInfo>> {
    let mut topics: Vec<TopicInfo> = Vec::new();
    let mut add = |channel: &mcap::Channel<'_>, messages: Option<u64>| {
        let (message_type, schema_encoding) = channel
            .schema
            .as_ref()
            .map(|s| (s.name.clone(), s.encoding.clone()))
            .unwrap_or_default();
        if let Some(known) = topics
            .iter_mut()
            .find(|t| t.topic == channel.topic && t.message_type == message_type)
        {
            known.messages = known.messages.zip(messages).map(|(a, b)| a + b);
            return;
        }
        topics.push(TopicInfo {
            topic: channel.topic.clone(),
            message_type,
            schema_encoding,
            message_encoding: channel.message_encoding.clone(),
            messages,
        });
    };
    match log.summary().filter(|s| !s.channels.is_empty()) {
        Some(summary) => {
            for channel in summary.channels.values() {
                let messages = summary.stats.as_ref().map(|s| {
                    s.channel_message_counts
                        .get(&channel.id)
                        .copied()
                        .unwrap_or(0)
                });
                add(channel, messages);
            }
        }
        None => {
            let mut counts: Vec<(std::sync::Arc<mcap::Channel<'static>>, u64)> = Vec::new();
            log.for_each_message(|m| {
                match counts.iter_mut().find(|(c, _)| c.id == m.channel.id) {
                    Some((_, n)) => *n += 1,
                    None => counts.push((std::sync::Arc::new(m.channel.clone()), 1)),
                }
                Ok(())
            })?;
            for (channel, n) in &counts {
                add(channel, Some(*n));
            }
        }
    }
    topics.sort_by(|a, b| a.topic.cmp(&b.topic));
    Ok(topics)
}

/// One topic's read: where from, and which numeric columns to keep.
struct Reading<'a> {
    log: &'a LogFile,
    topic: &'a str,
    origin: &'a str,
    columns: &'a [String],
}

impl Reading<'_> {
    /// Every message of the topic decoded as `M`, as a table in log-time order.
    fn messages<M: RosMessage>(&self) -> Result<Ros2Table> {
        let all = M::column_names();
        let available: Vec<String> = TIME_COLUMNS
            .iter()
            .map(|s| s.to_string())
            .chain(all.iter().cloned())
            .collect();
        let mut kept = Vec::new();
        for name in self.columns {
            match all.iter().position(|n| n == name) {
                Some(k) => kept.push(k),
                None if TIME_COLUMNS.contains(&name.as_str()) => {}
                None => return Err(missing_column(self.origin, name, &available)),
            }
        }
        if self.columns.is_empty() {
            kept = (0..all.len()).collect();
        }

        let mut rows: Vec<Row> = Vec::new();
        let mut walker = Walker::values();
        self.log.for_each_message(|m| {
            if m.topic() != self.topic {
                return Ok(());
            }
            let message: M = self.decode(&m)?;
            walker.values.clear();
            message.walk(&mut walker);
            let stamp = &message.header().stamp;
            rows.push(Row {
                log_time_ns: m.log_time.as_nanos(),
                publish_time_ns: m.publish_time.as_nanos(),
                stamp_ns: i128::from(stamp.sec) * 1_000_000_000 + i128::from(stamp.nanosec),
                values: kept.iter().map(|&k| walker.values[k]).collect(),
            });
            Ok(())
        })?;
        // Stable: messages of one log time keep their file order.
        rows.sort_by_key(|r| r.log_time_ns);

        let numbers = kept
            .iter()
            .enumerate()
            .map(|(j, &k)| (all[k].clone(), rows.iter().map(|r| r.values[j]).collect()))
            .collect();
        Ok(Ros2Table {
            origin: self.origin.to_string(),
            available,
            log_time_ns: rows.iter().map(|r| r.log_time_ns).collect(),
            publish_time_ns: rows.iter().map(|r| r.publish_time_ns).collect(),
            stamp_ns: rows.iter().map(|r| r.stamp_ns).collect(),
            numbers,
        })
    }

    /// One message body as `M`; an error names the topic, log time and sequence.
    fn decode<M: RosMessage>(&self, m: &RawMessage<'_>) -> Result<M> {
        let fail = |reason: String| Error::Import {
            origin: format!(
                "{}, message at log time {} ({} ns, sequence {})",
                self.origin,
                m.log_time,
                m.log_time.as_nanos(),
                m.sequence
            ),
            reason,
        };
        if m.schema_name() != M::TYPE {
            return Err(fail(format!(
                "a channel of type `{}` on a topic of type `{}`",
                m.schema_name(),
                M::TYPE
            )));
        }
        decode_cdr::<M>(m.data).map_err(|e| fail(format!("does not decode as {}: {e}", M::TYPE)))
    }
}

/// A message's values, before the rows become columns.
struct Row {
    log_time_ns: u64,
    publish_time_ns: u64,
    stamp_ns: i128,
    values: Vec<f64>,
}

fn missing_column(origin: &str, name: &str, available: &[String]) -> Error {
    Error::Import {
        origin: origin.to_string(),
        reason: format!("no column `{name}`; columns: {}", available.join(", ")),
    }
}

/// Decodes a CDR message body (encapsulation header, then the fields) as `M`. Only plain
/// CDR (`00 00` big-endian, `00 01` little-endian) is what ROS 2 writes; a parameter-list
/// or XCDR2 body is refused rather than misread.
fn decode_cdr<M: DeserializeOwned>(data: &[u8]) -> std::result::Result<M, String> {
    match data {
        [0, 0 | 1, ..] => {}
        [a, b, ..] => {
            return Err(format!(
                "encapsulation {a:02x}{b:02x}, not plain CDR (0000 CDR_BE, 0001 CDR_LE)"
            ));
        }
        _ => return Err(format!("{} bytes, no CDR encapsulation header", data.len())),
    }
    // The limit makes a length field past the body an error, not a large allocation.
    cdr::deserialize_from::<_, M, _>(data, cdr::Bounded(data.len() as u64))
        .map_err(|e| e.to_string())
}

/// A topic's table: the exact time columns and the numeric columns read.
#[derive(Clone, Debug)]
pub struct Ros2Table {
    origin: String,
    /// Every column the type has, the time columns first.
    available: Vec<String>,
    log_time_ns: Vec<u64>,
    publish_time_ns: Vec<u64>,
    stamp_ns: Vec<i128>,
    /// The numeric columns read, by name.
    numbers: Vec<(String, Vec<f64>)>,
}

impl Ros2Table {
    /// A time column's exact values and its unit, when `name` is one.
    fn time_column(&self, name: &str) -> Option<(Vec<i128>, TimeUnit)> {
        match name {
            LOG_TIME => Some((
                self.log_time_ns.iter().map(|&t| i128::from(t)).collect(),
                TimeUnit::Nanoseconds,
            )),
            PUBLISH_TIME => Some((
                self.publish_time_ns
                    .iter()
                    .map(|&t| i128::from(t))
                    .collect(),
                TimeUnit::Nanoseconds,
            )),
            HEADER_STAMP => Some((self.stamp_ns.clone(), TimeUnit::Seconds)),
            _ => None,
        }
    }
}

impl Table for Ros2Table {
    fn origin(&self) -> String {
        self.origin.clone()
    }

    fn rows(&self) -> usize {
        self.log_time_ns.len()
    }

    fn columns(&self) -> Vec<String> {
        self.available.clone()
    }

    fn numbers(&self, name: &str) -> Result<Vec<f64>> {
        if let Some((times_ns, unit)) = self.time_column(name) {
            let per_unit = unit.nanos() as f64;
            return Ok(times_ns.iter().map(|&t| t as f64 / per_unit).collect());
        }
        if let Some((_, values)) = self.numbers.iter().find(|(n, _)| n == name) {
            return Ok(values.clone());
        }
        if self.available.iter().any(|n| n == name) {
            let read: Vec<&str> = self.numbers.iter().map(|(n, _)| n.as_str()).collect();
            return Err(Error::Import {
                origin: self.origin.clone(),
                reason: format!(
                    "column `{name}` was not read; the stream's columns: {}",
                    read.join(", ")
                ),
            });
        }
        Err(missing_column(&self.origin, name, &self.available))
    }

    /// Exact for the time columns, in their own unit (`log_time`, `publish_time`: ns;
    /// `header.stamp`: s); another unit for them is an error, not a scaled guess.
    fn times_ns(&self, name: &str, unit: TimeUnit) -> Result<Vec<Option<i128>>> {
        let Some((times_ns, own)) = self.time_column(name) else {
            let values = self.numbers(name)?;
            let per_unit = unit.nanos() as f64;
            return Ok(values
                .iter()
                .map(|v| v.is_finite().then(|| (v * per_unit).round() as i128))
                .collect());
        };
        if unit != own {
            return Err(Error::Import {
                origin: self.origin.clone(),
                reason: format!(
                    "time column `{name}` is in {}, not {}",
                    unit_name(own),
                    unit_name(unit)
                ),
            });
        }
        Ok(times_ns.into_iter().map(Some).collect())
    }
}

fn unit_name(unit: TimeUnit) -> &'static str {
    match unit {
        TimeUnit::Seconds => "s",
        TimeUnit::Milliseconds => "ms",
        TimeUnit::Microseconds => "µs",
        TimeUnit::Nanoseconds => "ns",
    }
}

// ---------------------------------------------------------------------------
// The messages: serde structs in the ROS 2 definitions' field order (CDR has no field
// names; the order is the layout).

/// Visits a message's numeric fields in order: their values, and once per type their
/// ROS field paths.
struct Walker {
    /// The path of the struct being visited, `pose.pose.` (kept only for names).
    path: String,
    names: Option<Vec<String>>,
    values: Vec<f64>,
}

impl Walker {
    fn values() -> Walker {
        Walker {
            path: String::new(),
            names: None,
            values: Vec::new(),
        }
    }

    fn num(&mut self, name: &str, value: f64) {
        if let Some(names) = &mut self.names {
            names.push(format!("{}{name}", self.path));
        }
        self.values.push(value);
    }

    fn nest(&mut self, name: &str, inner: &impl Walk) {
        let len = self.path.len();
        if self.names.is_some() {
            self.path.push_str(name);
            self.path.push('.');
        }
        inner.walk(self);
        self.path.truncate(len);
    }

    fn array<const N: usize>(&mut self, name: &str, array: &Fixed<N>) {
        for (k, &value) in array.0.iter().enumerate() {
            if let Some(names) = &mut self.names {
                names.push(format!("{}{name}.{k}", self.path));
            }
            self.values.push(value);
        }
    }
}

/// A message part whose numeric fields a [`Walker`] visits.
trait Walk {
    fn walk(&self, w: &mut Walker);
}

/// A stamped ROS 2 message type gyrostar reads.
trait RosMessage: DeserializeOwned + Default + Walk {
    /// The type's name in a schema.
    const TYPE: &'static str;

    fn header(&self) -> &Header;

    /// The numeric columns, in field order.
    fn column_names() -> Vec<String> {
        let mut w = Walker {
            names: Some(Vec::new()),
            ..Walker::values()
        };
        Self::default().walk(&mut w);
        w.names.unwrap_or_default()
    }
}

/// `float64[N]`: N values and no length (a fixed CDR array; serde's own arrays stop at 32).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Fixed<const N: usize>([f64; N]);

impl<const N: usize> Default for Fixed<N> {
    fn default() -> Self {
        Fixed([0.0; N])
    }
}

impl<const N: usize> Serialize for Fixed<N> {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        let mut tuple = serializer.serialize_tuple(N)?;
        for value in &self.0 {
            tuple.serialize_element(value)?;
        }
        tuple.end()
    }
}

impl<'de, const N: usize> Deserialize<'de> for Fixed<N> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        struct FixedVisitor<const N: usize>;
        impl<'de, const N: usize> Visitor<'de> for FixedVisitor<N> {
            type Value = Fixed<N>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "float64[{N}]")
            }
            fn visit_seq<A: SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> std::result::Result<Fixed<N>, A::Error> {
                let mut out = [0.0; N];
                for (k, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| serde::de::Error::invalid_length(k, &self))?;
                }
                Ok(Fixed(out))
            }
        }
        deserializer.deserialize_tuple(N, FixedVisitor::<N>)
    }
}

/// A CDR `string` read as its bytes (length, then bytes with the NUL): the same wire
/// form as a `sequence<uint8>`, which serde reads without trusting the length for an
/// allocation. gyrostar uses no frame name, so the text is not kept as a `String`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Text(Vec<u8>);

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Header {
    stamp: Time,
    frame_id: Text,
}

/// `geometry_msgs/msg/Vector3` (and `Point`, the same three `float64`s).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

impl Walk for Vector3 {
    fn walk(&self, w: &mut Walker) {
        w.num("x", self.x);
        w.num("y", self.y);
        w.num("z", self.z);
    }
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

impl Walk for Quaternion {
    fn walk(&self, w: &mut Walker) {
        w.num("x", self.x);
        w.num("y", self.y);
        w.num("z", self.z);
        w.num("w", self.w);
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Pose {
    position: Vector3,
    orientation: Quaternion,
}

impl Walk for Pose {
    fn walk(&self, w: &mut Walker) {
        w.nest("position", &self.position);
        w.nest("orientation", &self.orientation);
    }
}

/// `geometry_msgs/msg/Twist`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Twist {
    linear: Vector3,
    angular: Vector3,
}

impl Walk for Twist {
    fn walk(&self, w: &mut Walker) {
        w.nest("linear", &self.linear);
        w.nest("angular", &self.angular);
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct PoseWithCovariance {
    pose: Pose,
    covariance: Fixed<36>,
}

impl Walk for PoseWithCovariance {
    fn walk(&self, w: &mut Walker) {
        w.nest("pose", &self.pose);
        w.array("covariance", &self.covariance);
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct TwistWithCovariance {
    twist: Twist,
    covariance: Fixed<36>,
}

impl Walk for TwistWithCovariance {
    fn walk(&self, w: &mut Walker) {
        w.nest("twist", &self.twist);
        w.array("covariance", &self.covariance);
    }
}

/// `sensor_msgs/msg/Imu`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Imu {
    header: Header,
    orientation: Quaternion,
    orientation_covariance: Fixed<9>,
    angular_velocity: Vector3,
    angular_velocity_covariance: Fixed<9>,
    linear_acceleration: Vector3,
    linear_acceleration_covariance: Fixed<9>,
}

impl Walk for Imu {
    fn walk(&self, w: &mut Walker) {
        w.nest("orientation", &self.orientation);
        w.array("orientation_covariance", &self.orientation_covariance);
        w.nest("angular_velocity", &self.angular_velocity);
        w.array(
            "angular_velocity_covariance",
            &self.angular_velocity_covariance,
        );
        w.nest("linear_acceleration", &self.linear_acceleration);
        w.array(
            "linear_acceleration_covariance",
            &self.linear_acceleration_covariance,
        );
    }
}

/// `geometry_msgs/msg/QuaternionStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct QuaternionStamped {
    header: Header,
    quaternion: Quaternion,
}

impl Walk for QuaternionStamped {
    fn walk(&self, w: &mut Walker) {
        w.nest("quaternion", &self.quaternion);
    }
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct PoseStamped {
    header: Header,
    pose: Pose,
}

impl Walk for PoseStamped {
    fn walk(&self, w: &mut Walker) {
        w.nest("pose", &self.pose);
    }
}

/// `geometry_msgs/msg/Vector3Stamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Vector3Stamped {
    header: Header,
    vector: Vector3,
}

impl Walk for Vector3Stamped {
    fn walk(&self, w: &mut Walker) {
        w.nest("vector", &self.vector);
    }
}

/// `geometry_msgs/msg/TwistStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct TwistStamped {
    header: Header,
    twist: Twist,
}

impl Walk for TwistStamped {
    fn walk(&self, w: &mut Walker) {
        w.nest("twist", &self.twist);
    }
}

/// `nav_msgs/msg/Odometry`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Odometry {
    header: Header,
    child_frame_id: Text,
    pose: PoseWithCovariance,
    twist: TwistWithCovariance,
}

impl Walk for Odometry {
    fn walk(&self, w: &mut Walker) {
        w.nest("pose", &self.pose);
        w.nest("twist", &self.twist);
    }
}

/// `sensor_msgs/msg/NavSatStatus`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct NavSatStatus {
    status: i8,
    service: u16,
}

impl Walk for NavSatStatus {
    fn walk(&self, w: &mut Walker) {
        w.num("status", f64::from(self.status));
        w.num("service", f64::from(self.service));
    }
}

/// `sensor_msgs/msg/NavSatFix`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
struct NavSatFix {
    header: Header,
    status: NavSatStatus,
    latitude: f64,
    longitude: f64,
    altitude: f64,
    position_covariance: Fixed<9>,
    position_covariance_type: u8,
}

impl Walk for NavSatFix {
    fn walk(&self, w: &mut Walker) {
        w.nest("status", &self.status);
        w.num("latitude", self.latitude);
        w.num("longitude", self.longitude);
        w.num("altitude", self.altitude);
        w.array("position_covariance", &self.position_covariance);
        w.num(
            "position_covariance_type",
            f64::from(self.position_covariance_type),
        );
    }
}

macro_rules! ros_message {
    ($($ty:ident = $name:literal),* $(,)?) => {
        $(impl RosMessage for $ty {
            const TYPE: &'static str = $name;
            fn header(&self) -> &Header {
                &self.header
            }
        })*
    };
}

ros_message! {
    Imu = "sensor_msgs/msg/Imu",
    QuaternionStamped = "geometry_msgs/msg/QuaternionStamped",
    PoseStamped = "geometry_msgs/msg/PoseStamped",
    Vector3Stamped = "geometry_msgs/msg/Vector3Stamped",
    TwistStamped = "geometry_msgs/msg/TwistStamped",
    Odometry = "nav_msgs/msg/Odometry",
    NavSatFix = "sensor_msgs/msg/NavSatFix",
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(sec: i32, nanosec: u32, frame: &str) -> Header {
        let mut frame_id = frame.as_bytes().to_vec();
        frame_id.push(0);
        Header {
            stamp: Time { sec, nanosec },
            frame_id: Text(frame_id),
        }
    }

    fn imu() -> Imu {
        let mut covariance = Fixed([0.0; 9]);
        covariance.0[4] = 2.5e-7;
        Imu {
            // 10 bytes of frame name (with its NUL): the quaternion after it is padded.
            header: header(1_700_000_000, 999_999_999, "gyro_box_"),
            orientation: Quaternion {
                x: 0.0,
                y: -0.0,
                z: 0.6,
                w: 0.8,
            },
            angular_velocity: Vector3 {
                x: 1e-3,
                y: -5e-324,
                z: 0.1 + 0.2,
            },
            angular_velocity_covariance: covariance,
            ..Imu::default()
        }
    }

    #[test]
    fn little_and_big_endian_bodies_decode_to_the_same_message() {
        let le = cdr::serialize::<_, _, cdr::CdrLe>(&imu(), cdr::Infinite).expect("encode");
        let be = cdr::serialize::<_, _, cdr::CdrBe>(&imu(), cdr::Infinite).expect("encode");
        assert_eq!(&le[..4], &[0, 1, 0, 0]);
        assert_eq!(&be[..4], &[0, 0, 0, 0]);
        for body in [&le, &be] {
            let decoded: Imu = decode_cdr(body).expect("decode");
            assert_eq!(decoded, imu());
            assert_eq!(decoded.angular_velocity.y.to_bits(), (-5e-324f64).to_bits());
        }
    }

    #[test]
    fn a_field_is_aligned_from_the_end_of_the_encapsulation_header() {
        let le = cdr::serialize::<_, _, cdr::CdrLe>(&imu(), cdr::Infinite).expect("encode");
        // header.stamp 8 bytes, frame_id 4 + 10, 2 bytes of padding: x at 24 after the
        // 4-byte encapsulation header.
        let x = f64::from_le_bytes(le[4 + 24..4 + 32].try_into().expect("8 bytes"));
        assert_eq!(x.to_bits(), 0.0f64.to_bits());
        let z = f64::from_le_bytes(le[4 + 40..4 + 48].try_into().expect("8 bytes"));
        assert_eq!(z.to_bits(), 0.6f64.to_bits());
    }

    #[test]
    fn a_cut_or_foreign_body_is_an_error_not_a_message() {
        let le = cdr::serialize::<_, _, cdr::CdrLe>(&imu(), cdr::Infinite).expect("encode");
        let cut = decode_cdr::<Imu>(&le[..le.len() - 1]);
        assert!(cut.is_err(), "{cut:?}");
        let mut parameter_list = le.clone();
        parameter_list[1] = 3;
        let e = decode_cdr::<Imu>(&parameter_list).expect_err("PL_CDR_LE refused");
        assert!(e.contains("0003"), "{e}");
        assert!(decode_cdr::<Imu>(&[0]).is_err());
        // A frame name claiming 4 GiB fails on the body's length, at once.
        let mut long = le;
        long[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode_cdr::<Imu>(&long).is_err());
    }

    #[test]
    fn columns_are_the_ros_field_paths_in_field_order() {
        let imu = Imu::column_names();
        assert_eq!(imu.len(), 4 + 9 + 3 + 9 + 3 + 9);
        assert_eq!(
            &imu[..5],
            [
                "orientation.x",
                "orientation.y",
                "orientation.z",
                "orientation.w",
                "orientation_covariance.0"
            ]
        );
        assert_eq!(imu[13], "angular_velocity.x");
        assert_eq!(imu[15], "angular_velocity.z");
        assert_eq!(imu[24], "angular_velocity_covariance.8");
        assert_eq!(imu[25], "linear_acceleration.x");
        let odometry = Odometry::column_names();
        assert_eq!(odometry[3], "pose.pose.orientation.x");
        assert_eq!(odometry[7], "pose.covariance.0");
        assert_eq!(odometry[43 + 3], "twist.twist.angular.x");
        assert_eq!(odometry.len(), 7 + 36 + 6 + 36);
        let fix = NavSatFix::column_names();
        assert_eq!(
            &fix[..5],
            [
                "status.status",
                "status.service",
                "latitude",
                "longitude",
                "altitude"
            ]
        );
        assert_eq!(fix[13], "position_covariance.8");
        assert_eq!(
            QuaternionStamped::column_names(),
            [
                "quaternion.x",
                "quaternion.y",
                "quaternion.z",
                "quaternion.w"
            ]
        );
        assert_eq!(PoseStamped::column_names()[0], "pose.position.x");
        assert_eq!(Vector3Stamped::column_names()[2], "vector.z");
        assert_eq!(TwistStamped::column_names()[5], "twist.angular.z");
    }

    #[test]
    fn a_nav_sat_fix_decodes_with_its_small_integers_aligned() {
        let fix = NavSatFix {
            header: header(-1, 5, "gps"),
            status: NavSatStatus {
                status: -1,
                service: 1,
            },
            latitude: 51.5,
            longitude: -0.125,
            altitude: 1e3,
            position_covariance: Fixed([0.25; 9]),
            position_covariance_type: 2,
        };
        for body in [
            cdr::serialize::<_, _, cdr::CdrLe>(&fix, cdr::Infinite).expect("encode"),
            cdr::serialize::<_, _, cdr::CdrBe>(&fix, cdr::Infinite).expect("encode"),
        ] {
            assert_eq!(decode_cdr::<NavSatFix>(&body).expect("decode"), fix);
        }
    }
}
