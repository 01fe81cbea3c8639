//! `import::dirfile`: a GetData dirfile, the recording format of the BLAST, SPIDER and
//! EBEX balloon experiments, read as the [`Table`]s of an import.
//!
//! A dirfile is a directory holding a `format` file, which names the fields, and one
//! binary file per raw field. Each field has its own samples per frame (spf), so a fast
//! gyro field and a slow star-camera field of the same frames differ in length: a stream
//! is the fields of one rate, with its own time field, and [`DirfileSource::table`]
//! refuses a stream whose fields differ in sample count. Every field is read whole (all
//! frames) through the GetData C library itself, which also handles the derived fields
//! (`LINCOM`, `BIT`, `PHASE`, …) and the compressed encodings a dirfile may use.
//!
//! Numbers are `f64` (GetData converts integer fields; `f32` widens exactly). Times from
//! an integer field (`INT64` nanoseconds, a `UINT32` frame counter) are read as `i64` or
//! `u64` and scaled in `i128`, so they are exact; a floating-point time field goes
//! through `f64` as [`Table::times_ns`] says.
//!
//! ## Cargo feature `dirfile`
//! This module is compiled only with `--features dirfile`, which links `libgetdata`
//! (Debian: `libgetdata-dev`; the binding is written against GetData 0.11's
//! `getdata.h`, and uses only functions present since 0.7). The feature is off by
//! default so that a machine without the library still builds and tests the crate;
//! there, [`super::open_dirfile`] returns an error saying how to get dirfile support.
//! The binding is a dozen hand-written declarations in `mod ffi` below, wrapped by
//! [`Dirfile`], which closes the dirfile on drop and turns every GetData error into an
//! [`Error::Import`] naming the dirfile and the field.

use std::ffi::{CStr, CString, c_char};
use std::path::{Path, PathBuf};
use std::ptr::NonNull;
use std::sync::{Mutex, MutexGuard};

use super::table::{Source, Table, TimeUnit};
use crate::error::{Error, Result};

/// The hand-written binding: the functions and constants of `/usr/include/getdata.h`
/// (GetData 0.11) that the reader needs, nothing else.
mod ffi {
    use std::ffi::{c_char, c_int, c_uint, c_ulong, c_void};

    /// `DIRFILE`, opaque.
    #[repr(C)]
    pub struct Dirfile {
        _private: [u8; 0],
    }

    /// `gd_type_t` and `gd_entype_t` are C enums, `int`-sized.
    pub type GdType = c_int;
    pub type GdEntype = c_int;

    /// `dirfile_flags`: open read only.
    pub const GD_RDONLY: c_ulong = 0x0000_0000;
    /// Error codes: no error (`GD_E_OK` "MUST be zero"); no such field.
    pub const GD_E_OK: c_int = 0;
    pub const GD_E_BAD_CODE: c_int = -3;

    /// `gd_type_t`: `GD_SIZEn | GD_SIGNED (0x020) | GD_IEEE754 (0x080) | GD_COMPLEX (0x100)`.
    pub const GD_UINT8: GdType = 0x001;
    pub const GD_INT8: GdType = 0x021;
    pub const GD_UINT16: GdType = 0x002;
    pub const GD_INT16: GdType = 0x022;
    pub const GD_UINT32: GdType = 0x004;
    pub const GD_INT32: GdType = 0x024;
    pub const GD_UINT64: GdType = 0x008;
    pub const GD_INT64: GdType = 0x028;
    pub const GD_FLOAT32: GdType = 0x084;
    pub const GD_FLOAT64: GdType = 0x088;
    pub const GD_COMPLEX64: GdType = 0x108;
    pub const GD_COMPLEX128: GdType = 0x110;

    /// `gd_entype_t`: no such entry; the scalar entries (`CONST`, `STRING`, `CARRAY`,
    /// `SARRAY`) carry `GD_SCALAR_ENTRY_BIT`; `SINDIR` is a vector of strings.
    pub const GD_NO_ENTRY: GdEntype = 0x00;
    pub const GD_SINDIR_ENTRY: GdEntype = 0x0F;
    pub const GD_SCALAR_ENTRY_BIT: GdEntype = 0x10;

    // The explicitly 64-bit API (`gd_nframes64`, `gd_getdata64`, with `gd_off64_t` an
    // `int64_t`) is what `getdata.h` maps `gd_nframes` and `gd_getdata` to under
    // `_FILE_OFFSET_BITS == 64`; declaring it directly keeps the offsets 64-bit on
    // every platform.
    #[link(name = "getdata")]
    unsafe extern "C" {
        pub fn gd_open(dirfilename: *const c_char, flags: c_ulong) -> *mut Dirfile;
        pub fn gd_discard(dirfile: *mut Dirfile) -> c_int;
        pub fn gd_error(dirfile: *const Dirfile) -> c_int;
        pub fn gd_error_string(
            dirfile: *const Dirfile,
            buffer: *mut c_char,
            buflen: usize,
        ) -> *mut c_char;
        pub fn gd_nframes64(dirfile: *mut Dirfile) -> i64;
        pub fn gd_spf(dirfile: *mut Dirfile, field_code: *const c_char) -> c_uint;
        pub fn gd_getdata64(
            dirfile: *mut Dirfile,
            field_code: *const c_char,
            first_frame: i64,
            first_samp: i64,
            num_frames: usize,
            num_samp: usize,
            return_type: GdType,
            data: *mut c_void,
        ) -> usize;
        pub fn gd_entry_type(dirfile: *mut Dirfile, field_code: *const c_char) -> GdEntype;
        pub fn gd_native_type(dirfile: *mut Dirfile, field_code: *const c_char) -> GdType;
        pub fn gd_field_list(dirfile: *mut Dirfile) -> *mut *const c_char;
        pub fn gd_nfields(dirfile: *mut Dirfile) -> c_uint;
    }
}

/// GetData keeps no promise about threads, so every call into it holds this lock.
static GETDATA: Mutex<()> = Mutex::new(());

fn getdata_lock() -> MutexGuard<'static, ()> {
    // The lock guards no data: a panic while it was held leaves nothing inconsistent.
    GETDATA
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// At most this many field names in an error (a BLAST dirfile has thousands).
const FIELDS_LISTED: usize = 60;

/// How a field's values are stored, which decides how it is read.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum FieldKind {
    /// `FLOAT32` or `FLOAT64`: read as `f64`.
    Float,
    /// `INT8` … `INT64`: read as `i64`.
    Signed,
    /// `UINT8` … `UINT64`: read as `u64`.
    Unsigned,
}

/// A sample type GetData converts a field to on reading (`gd_getdata`'s return type).
trait Sample: Copy + Default {
    const GD_TYPE: ffi::GdType;
}

impl Sample for f64 {
    const GD_TYPE: ffi::GdType = ffi::GD_FLOAT64;
}

impl Sample for i64 {
    const GD_TYPE: ffi::GdType = ffi::GD_INT64;
}

impl Sample for u64 {
    const GD_TYPE: ffi::GdType = ffi::GD_UINT64;
}

/// A dirfile opened read-only through GetData; discarded (closed without writing) on
/// drop. Every method reads GetData's error after its call and returns it as an
/// [`Error::Import`] naming the dirfile and the field.
pub struct Dirfile {
    raw: NonNull<ffi::Dirfile>,
    path: PathBuf,
}

impl Dirfile {
    /// Opens the dirfile at `path` read-only (`gd_open` with `GD_RDONLY`): a missing
    /// directory, one without a `format` file or a format file GetData cannot parse is
    /// an error.
    pub fn open(path: &Path) -> Result<Dirfile> {
        let origin = format!("dirfile {}", path.display());
        let c_path =
            CString::new(path.as_os_str().as_encoded_bytes()).map_err(|_| Error::Import {
                origin: origin.clone(),
                reason: "the path holds a NUL byte".into(),
            })?;
        let raw = {
            let _lock = getdata_lock();
            // SAFETY: `c_path` is a NUL-terminated string that outlives the call.
            unsafe { ffi::gd_open(c_path.as_ptr(), ffi::GD_RDONLY) }
        };
        let raw = NonNull::new(raw).ok_or_else(|| Error::Import {
            origin,
            reason: "GetData could not allocate a dirfile (out of memory)".into(),
        })?;
        // Even a failed open returns a DIRFILE (holding the error), freed by `Drop`,
        // which takes the lock: it is released before an error drops the dirfile.
        let dirfile = Dirfile {
            raw,
            path: path.to_path_buf(),
        };
        {
            let _lock = getdata_lock();
            dirfile.check(None)
        }?;
        Ok(dirfile)
    }

    /// The path the dirfile was opened at.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The number of frames (`gd_nframes`), from the reference field's length.
    pub fn nframes(&self) -> Result<u64> {
        let _lock = getdata_lock();
        // SAFETY: `raw` is a live DIRFILE until `Drop`.
        let nframes = unsafe { ffi::gd_nframes64(self.raw.as_ptr()) };
        self.check(None)?;
        u64::try_from(nframes).map_err(|_| self.error(None, format!("{nframes} frames")))
    }

    /// Every field's name (`gd_field_list`, in GetData's order), `INDEX` among them.
    pub fn field_list(&self) -> Result<Vec<String>> {
        let _lock = getdata_lock();
        let names = self.fields_locked();
        self.check(None)?;
        Ok(names)
    }

    /// The fields' names, with the GetData lock held by the caller; none on an error.
    fn fields_locked(&self) -> Vec<String> {
        // SAFETY: `raw` is live; the NULL-terminated list and its strings belong to the
        // DIRFILE and stay valid until the next `gd_field_list`, which the caller's lock
        // keeps away until they are copied; `gd_nfields` does not touch them.
        unsafe {
            let list = ffi::gd_field_list(self.raw.as_ptr());
            if list.is_null() || ffi::gd_error(self.raw.as_ptr()) != ffi::GD_E_OK {
                return Vec::new();
            }
            let count = ffi::gd_nfields(self.raw.as_ptr()) as usize;
            let mut names = Vec::with_capacity(count);
            for i in 0..count {
                let name = *list.add(i);
                if name.is_null() {
                    break;
                }
                names.push(CStr::from_ptr(name).to_string_lossy().into_owned());
            }
            names
        }
    }

    /// The field's samples per frame (`gd_spf`). A missing field is an error that lists
    /// the dirfile's fields.
    pub fn spf(&self, field: &str) -> Result<u32> {
        let code = self.field_code(field)?;
        let _lock = getdata_lock();
        // SAFETY: `raw` is live and `code` NUL-terminated.
        let spf = unsafe { ffi::gd_spf(self.raw.as_ptr(), code.as_ptr()) };
        self.check_field(field)?;
        Ok(spf)
    }

    /// How the field is stored (`gd_entry_type`, `gd_native_type`). A missing field, a
    /// scalar entry (`CONST`, `STRING`, …), a string or complex field is an error.
    pub fn field_kind(&self, field: &str) -> Result<FieldKind> {
        let code = self.field_code(field)?;
        let _lock = getdata_lock();
        // SAFETY: `raw` is live and `code` NUL-terminated.
        let entry_type = unsafe { ffi::gd_entry_type(self.raw.as_ptr(), code.as_ptr()) };
        self.check_field(field)?;
        if entry_type == ffi::GD_NO_ENTRY {
            return Err(self.missing_field(field));
        }
        // (`GD_ALIAS_ENTRY` is −1, all bits set: not a scalar.)
        if entry_type > 0 && entry_type & ffi::GD_SCALAR_ENTRY_BIT != 0 {
            return Err(self.error(
                Some(field),
                "a scalar entry (CONST, STRING, CARRAY or SARRAY), not a field of samples".into(),
            ));
        }
        if entry_type == ffi::GD_SINDIR_ENTRY {
            return Err(self.error(Some(field), "a SINDIR field of strings, not numbers".into()));
        }
        // SAFETY: as above.
        let native = unsafe { ffi::gd_native_type(self.raw.as_ptr(), code.as_ptr()) };
        self.check_field(field)?;
        match native {
            ffi::GD_FLOAT32 | ffi::GD_FLOAT64 => Ok(FieldKind::Float),
            ffi::GD_INT8 | ffi::GD_INT16 | ffi::GD_INT32 | ffi::GD_INT64 => Ok(FieldKind::Signed),
            ffi::GD_UINT8 | ffi::GD_UINT16 | ffi::GD_UINT32 | ffi::GD_UINT64 => {
                Ok(FieldKind::Unsigned)
            }
            ffi::GD_COMPLEX64 | ffi::GD_COMPLEX128 => Err(self.error(
                Some(field),
                "a complex field: an import reads real numbers only".into(),
            )),
            other => Err(self.error(
                Some(field),
                format!("a field of GetData type {other:#x}, which an import cannot read"),
            )),
        }
    }

    /// The field's samples over all `nframes` frames (`gd_getdata`, converted by GetData
    /// to `T`); fewer if the field's data ends early.
    fn read<T: Sample>(&self, field: &str, spf: u32, nframes: u64) -> Result<Vec<T>> {
        let code = self.field_code(field)?;
        let samples = u64::from(spf)
            .checked_mul(nframes)
            .and_then(|n| usize::try_from(n).ok())
            .ok_or_else(|| {
                self.error(
                    Some(field),
                    format!("{spf} samples per frame × {nframes} frames is too many to read"),
                )
            })?;
        let mut data: Vec<T> = Vec::new();
        data.try_reserve_exact(samples).map_err(|_| {
            self.error(
                Some(field),
                format!("no memory for {samples} samples ({spf} per frame × {nframes} frames)"),
            )
        })?;
        data.resize(samples, T::default());
        if samples == 0 {
            return Ok(data);
        }
        let _lock = getdata_lock();
        // SAFETY: `raw` is live, `code` NUL-terminated, and `data` holds `samples`
        // values of the type `T::GD_TYPE` names, which is all GetData writes.
        let read = unsafe {
            ffi::gd_getdata64(
                self.raw.as_ptr(),
                code.as_ptr(),
                0,
                0,
                0,
                samples,
                T::GD_TYPE,
                data.as_mut_ptr().cast(),
            )
        };
        self.check_field(field)?;
        data.truncate(read);
        Ok(data)
    }

    /// `field` as a C string; a NUL byte in it is an error.
    fn field_code(&self, field: &str) -> Result<CString> {
        CString::new(field)
            .map_err(|_| self.error(Some(field), "the field name holds a NUL byte".into()))
    }

    /// GetData's error after a call about the dirfile, if any. This and the other
    /// private helpers that call GetData expect the caller to hold the lock.
    fn check(&self, field: Option<&str>) -> Result<()> {
        // SAFETY: `raw` is live.
        let code = unsafe { ffi::gd_error(self.raw.as_ptr()) };
        if code == ffi::GD_E_OK {
            return Ok(());
        }
        Err(self.error(field, format!("GetData: {}", self.error_string())))
    }

    /// GetData's error after a call about `field`; no such field lists the fields.
    fn check_field(&self, field: &str) -> Result<()> {
        // SAFETY: `raw` is live.
        if unsafe { ffi::gd_error(self.raw.as_ptr()) } == ffi::GD_E_BAD_CODE {
            return Err(self.missing_field(field));
        }
        self.check(Some(field))
    }

    /// The text of GetData's current error (`gd_error_string`).
    fn error_string(&self) -> String {
        let mut buffer = [0 as c_char; 1024];
        // SAFETY: `raw` is live; GetData writes at most `buffer.len()` bytes, NUL
        // included, into `buffer`, and returns it (or NULL).
        let text =
            unsafe { ffi::gd_error_string(self.raw.as_ptr(), buffer.as_mut_ptr(), buffer.len()) };
        if text.is_null() {
            return "unknown error".into();
        }
        // SAFETY: GetData NUL-terminated the text in `buffer`.
        unsafe { CStr::from_ptr(buffer.as_ptr()) }
            .to_string_lossy()
            .into_owned()
    }

    /// No field `field`: the error lists the dirfile's fields (the first
    /// [`FIELDS_LISTED`]). Called with the GetData lock held.
    fn missing_field(&self, field: &str) -> Error {
        let names = self.fields_locked();
        let mut listed = names
            .iter()
            .take(FIELDS_LISTED)
            .map(String::as_str)
            .collect::<Vec<_>>()
            .join(", ");
        if names.len() > FIELDS_LISTED {
            listed.push_str(&format!(" and {} more", names.len() - FIELDS_LISTED));
        }
        self.error(
            Some(field),
            format!("no such field; the dirfile's fields: {listed}"),
        )
    }

    fn error(&self, field: Option<&str>, reason: String) -> Error {
        let origin = match field {
            Some(field) => format!("dirfile {} field {field}", self.path.display()),
            None => format!("dirfile {}", self.path.display()),
        };
        Error::Import { origin, reason }
    }
}

impl Drop for Dirfile {
    fn drop(&mut self) {
        let _lock = getdata_lock();
        // SAFETY: `raw` came from `gd_open` and is discarded once. Opened read-only,
        // there is nothing to write: a failure to free can only leak.
        unsafe {
            ffi::gd_discard(self.raw.as_ptr());
        }
    }
}

/// One field's samples, as GetData read them.
enum Samples {
    Float(Vec<f64>),
    Signed(Vec<i64>),
    Unsigned(Vec<u64>),
}

impl Samples {
    fn len(&self) -> usize {
        match self {
            Samples::Float(v) => v.len(),
            Samples::Signed(v) => v.len(),
            Samples::Unsigned(v) => v.len(),
        }
    }
}

/// A dirfile as an import's [`Source`]: every stream's table is a set of its fields.
pub struct DirfileSource {
    dirfile: Dirfile,
}

impl DirfileSource {
    /// Opens the dirfile at `path` (see [`Dirfile::open`]).
    pub fn open(path: impl AsRef<Path>) -> Result<DirfileSource> {
        Ok(DirfileSource {
            dirfile: Dirfile::open(path.as_ref())?,
        })
    }

    /// The open dirfile.
    pub fn dirfile(&self) -> &Dirfile {
        &self.dirfile
    }

    fn error(&self, reason: String) -> Error {
        self.dirfile.error(None, reason)
    }
}

impl Source for DirfileSource {
    fn describe(&self) -> String {
        format!("dirfile {}", self.dirfile.path.display())
    }

    /// The fields `columns`, each read whole. `locator` must be `None`: a dirfile has
    /// no per-stream files. The fields must have the same number of samples.
    fn table(&mut self, locator: Option<&str>, columns: &[String]) -> Result<Box<dyn Table>> {
        if let Some(locator) = locator {
            return Err(self.error(format!(
                "a dirfile stream names no `file` or `topic` (this one names `{locator}`): \
                 all its fields are in the dirfile"
            )));
        }
        let mut names: Vec<String> = Vec::with_capacity(columns.len());
        for column in columns {
            if !names.contains(column) {
                names.push(column.clone());
            }
        }
        let nframes = self.dirfile.nframes()?;
        let mut samples = Vec::with_capacity(names.len());
        let mut counts = Vec::with_capacity(names.len());
        for name in &names {
            let kind = self.dirfile.field_kind(name)?;
            let spf = self.dirfile.spf(name)?;
            let field = match kind {
                FieldKind::Float => Samples::Float(self.dirfile.read(name, spf, nframes)?),
                FieldKind::Signed => Samples::Signed(self.dirfile.read(name, spf, nframes)?),
                FieldKind::Unsigned => Samples::Unsigned(self.dirfile.read(name, spf, nframes)?),
            };
            counts.push(format!("`{name}` {} (spf {spf})", field.len()));
            samples.push(field);
        }
        let rows = samples.first().map_or(0, Samples::len);
        if samples.iter().any(|field| field.len() != rows) {
            return Err(self.error(format!(
                "the fields of one stream must have the same number of samples, but over \
                 {nframes} frames: {}; fields at different samples per frame belong to \
                 different streams, each with its own time field",
                counts.join(", ")
            )));
        }
        Ok(Box::new(DirfileTable {
            origin: self.describe(),
            names,
            samples,
            rows,
        }))
    }
}

/// The fields of one stream, read whole.
struct DirfileTable {
    origin: String,
    names: Vec<String>,
    samples: Vec<Samples>,
    rows: usize,
}

impl DirfileTable {
    fn column(&self, name: &str) -> Result<&Samples> {
        match self.names.iter().position(|n| n == name) {
            Some(i) => Ok(&self.samples[i]),
            None => Err(Error::Import {
                origin: format!("{} field {name}", self.origin),
                reason: format!(
                    "not among the stream's fields, which are: {}",
                    self.names.join(", ")
                ),
            }),
        }
    }
}

impl Table for DirfileTable {
    fn origin(&self) -> String {
        self.origin.clone()
    }

    fn rows(&self) -> usize {
        self.rows
    }

    fn columns(&self) -> Vec<String> {
        self.names.clone()
    }

    /// The field as `f64`; an integer beyond 2⁵³ rounds to the nearest `f64`.
    fn numbers(&self, name: &str) -> Result<Vec<f64>> {
        Ok(match self.column(name)? {
            Samples::Float(v) => v.clone(),
            Samples::Signed(v) => v.iter().map(|&x| x as f64).collect(),
            Samples::Unsigned(v) => v.iter().map(|&x| x as f64).collect(),
        })
    }

    /// An integer field scaled exactly in `i128`; a floating-point field through `f64`,
    /// `None` where it is not finite.
    fn times_ns(&self, name: &str, unit: TimeUnit) -> Result<Vec<Option<i128>>> {
        let nanos = unit.nanos();
        Ok(match self.column(name)? {
            Samples::Signed(v) => v.iter().map(|&x| Some(i128::from(x) * nanos)).collect(),
            Samples::Unsigned(v) => v.iter().map(|&x| Some(i128::from(x) * nanos)).collect(),
            Samples::Float(v) => v
                .iter()
                .map(|&x| x.is_finite().then(|| (x * nanos as f64).round() as i128))
                .collect(),
        })
    }
}
