//! `import`: a team's own recording into a gyrostar flight log.
//!
//! A foreign recording (a CSV file, a GetData dirfile, a ROS 2 MCAP bag) is read as
//! [`Table`]s of named columns, one per stream the spec describes (gyro rates, attitude
//! fixes, GPS, a ground-truth attitude). The spec (`spec.rs`) says what the recording
//! leaves implicit: time base and clock, units, the IMU-to-camera rotation, the fixes'
//! quaternion convention and frame. `build.rs` turns the tables into the catalogue's
//! domain values, and `pipeline::import` writes them as a normal flight log.
//!
//! Sources: `csv` (always), `dirfile` (GetData's C library, cargo feature `dirfile`),
//! `ros2` (CDR-encoded `sensor_msgs/msg/Imu` and quaternion topics in an MCAP bag).

pub mod ros2;
pub mod table;

pub use table::{Source, Table, TimeUnit};
