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

pub mod build;
pub mod clock;
pub mod csv;
#[cfg(feature = "dirfile")]
pub mod dirfile;
pub mod ros2;
pub mod spec;
pub mod table;

pub use table::{Source, Table, TimeUnit};

/// The dirfile at `path` as a [`Source`], read through GetData (`dirfile::DirfileSource`).
/// Without the cargo feature `dirfile` this is an error saying how to get it.
pub fn open_dirfile(path: &std::path::Path) -> crate::error::Result<Box<dyn Source>> {
    #[cfg(feature = "dirfile")]
    {
        Ok(Box::new(dirfile::DirfileSource::open(path)?))
    }
    #[cfg(not(feature = "dirfile"))]
    {
        Err(crate::error::Error::Import {
            origin: format!("dirfile {}", path.display()),
            reason: "this gyrostar was built without dirfile support: install libgetdata \
                     (Debian: libgetdata-dev) and build with `--features dirfile`"
                .into(),
        })
    }
}
