//! Status codes, the thread-local last error, and the guard every exported call runs in: it turns an
//! error into a status and a message, and a panic (a bug) into `KDS_ERROR_INTERNAL`, so that no Rust
//! panic unwinds into C.

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// What a call returns: `KDS_OK`, or the kind of error (`kds_last_error()` gives the sentence).
#[repr(C)]
#[allow(non_camel_case_types)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KdsStatus {
    /// Done.
    KDS_OK = 0,
    /// A pointer argument that must not be null was null, or was not aligned for its type.
    KDS_ERROR_NULL_POINTER = 1,
    /// An argument out of its domain: an unknown preset, a sample percent outside (0, 100], a stride
    /// below 12 bytes, more than 8 rays for a packet, buffers that overlap.
    KDS_ERROR_INVALID_ARGUMENT = 2,
    /// An index past its array: a triangle's vertex index past the vertices, a start leaf that is not a
    /// leaf of this tree.
    KDS_ERROR_OUT_OF_RANGE = 3,
    /// A vertex coordinate that is NaN or infinite.
    KDS_ERROR_NON_FINITE = 4,
    /// A count whose byte size (or vertex, triangle or face number) overflows.
    KDS_ERROR_OVERFLOW = 5,
    /// A file that cannot be read or written.
    KDS_ERROR_IO = 6,
    /// A file that is not a mesh (or not a saved kdsample tree), or that is malformed (the message
    /// names the line).
    KDS_ERROR_FORMAT = 7,
    /// A scene with no triangle to build a tree over (no geometry, or every triangle degenerate).
    KDS_ERROR_EMPTY_SCENE = 8,
    /// A bug in kdsample (a caught Rust panic): please report the message.
    KDS_ERROR_INTERNAL = 9,
}

/// An error on its way to C: the status and the sentence `kds_last_error()` will give.
#[derive(Debug)]
pub(crate) struct ApiError {
    pub status: KdsStatus,
    pub message: String,
}

impl ApiError {
    pub fn new(status: KdsStatus, message: impl Into<String>) -> Self {
        ApiError { status, message: message.into() }
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Self::new(KdsStatus::KDS_ERROR_INVALID_ARGUMENT, message)
    }

    pub fn overflow(what: &str) -> Self {
        Self::new(KdsStatus::KDS_ERROR_OVERFLOW, format!("{what}: the count overflows"))
    }

    /// A core error as C sees it: file problems as I/O or format errors, the rest as invalid arguments.
    pub fn core(e: kd::Error) -> Self {
        use kd::scene::SceneError as S;
        let status = match &e {
            kd::Error::Scene(S::Io { .. } | S::Folder { .. }) => KdsStatus::KDS_ERROR_IO,
            kd::Error::Scene(S::NoFaces { .. } | S::AllDegenerate { .. }) => KdsStatus::KDS_ERROR_EMPTY_SCENE,
            kd::Error::Scene(S::NonFinite { .. }) => KdsStatus::KDS_ERROR_NON_FINITE,
            kd::Error::Scene(S::UnknownBuiltin { .. } | S::BadBuiltinSize { .. }) => {
                KdsStatus::KDS_ERROR_INVALID_ARGUMENT
            }
            kd::Error::Scene(_) => KdsStatus::KDS_ERROR_FORMAT,
            kd::Error::Params(_) | kd::Error::Input(_) => KdsStatus::KDS_ERROR_INVALID_ARGUMENT,
        };
        Self::new(status, e.to_string())
    }
}

pub(crate) type ApiResult<T = ()> = Result<T, ApiError>;

thread_local! {
    /// The message of this thread's last failed call (`kds_last_error`).
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_last_error(message: &str) {
    // A message never holds a NUL in practice; if one did (a file name), it is cut there.
    let text = CString::new(message.split('\0').next().unwrap_or_default()).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = text);
}

/// Runs an exported call's body: its error becomes a status and this thread's last error, and a panic
/// is caught (it must not unwind into C) and reported as `KDS_ERROR_INTERNAL`.
#[inline(always)]
pub(crate) fn guard(body: impl FnOnce() -> ApiResult) -> KdsStatus {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => KdsStatus::KDS_OK,
        Ok(Err(e)) => {
            set_last_error(&e.message);
            e.status
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic without a message".into());
            set_last_error(&format!("internal error (a bug in kdsample; please report it): {what}"));
            KdsStatus::KDS_ERROR_INTERNAL
        }
    }
}

/// `p` as a shared reference, or `KDS_ERROR_NULL_POINTER` naming argument `what` when it is null or
/// misaligned.
///
/// # Safety
/// A non-null, aligned `p` must point to a valid `T` that outlives `'a` and that no one writes while
/// the reference lives (the C caller's side of every call's contract).
#[inline(always)]
pub(crate) unsafe fn arg<'a, T>(p: *const T, what: &str) -> ApiResult<&'a T> {
    if p.is_null() || !p.is_aligned() {
        return Err(null_error(what, p.is_null()));
    }
    // SAFETY: non-null and aligned (checked above); valid and unaliased by the caller's contract.
    Ok(unsafe { &*p })
}

/// A copy of `*p` (a small input struct: a ray), or `KDS_ERROR_NULL_POINTER` naming `what`. Copying
/// instead of borrowing lets an input and an output argument be the same memory.
///
/// # Safety
/// A non-null, aligned `p` must point to a valid `T`.
#[inline(always)]
pub(crate) unsafe fn read<T: Copy>(p: *const T, what: &str) -> ApiResult<T> {
    if p.is_null() || !p.is_aligned() {
        return Err(null_error(what, p.is_null()));
    }
    // SAFETY: non-null and aligned (checked above); a valid `T` by the caller's contract.
    Ok(unsafe { p.read() })
}

/// Writes `value` to `*p` (a small output struct), or `KDS_ERROR_NULL_POINTER` naming `what`.
///
/// # Safety
/// A non-null, aligned `p` must be writable for a `T`.
#[inline(always)]
pub(crate) unsafe fn write<T: Copy>(p: *mut T, value: T, what: &str) -> ApiResult {
    if p.is_null() || !p.is_aligned() {
        return Err(null_error(what, p.is_null()));
    }
    // SAFETY: non-null and aligned (checked above); writable by the caller's contract. `T: Copy` has
    // no destructor, so overwriting without dropping the old value loses nothing.
    unsafe { p.write(value) };
    Ok(())
}

/// `p` as an exclusive reference (an output argument); see [`arg`].
///
/// # Safety
/// As [`arg`], and nothing else may read or write `*p` while the reference lives.
#[inline(always)]
pub(crate) unsafe fn out<'a, T>(p: *mut T, what: &str) -> ApiResult<&'a mut T> {
    if p.is_null() || !p.is_aligned() {
        return Err(null_error(what, p.is_null()));
    }
    // SAFETY: non-null and aligned (checked above); valid and exclusive by the caller's contract.
    Ok(unsafe { &mut *p })
}

#[cold]
fn null_error(what: &str, null: bool) -> ApiError {
    let why = if null { "is null" } else { "is not aligned for its type" };
    ApiError::new(KdsStatus::KDS_ERROR_NULL_POINTER, format!("{what}: {why}"))
}

/// The byte size of `count` items of `T`, refused when it would not fit a slice (`isize::MAX`).
fn checked_bytes<T>(count: usize, what: &str) -> ApiResult<usize> {
    count.checked_mul(size_of::<T>()).filter(|&b| b <= isize::MAX as usize).ok_or_else(|| ApiError::overflow(what))
}

/// `count` items at `p` as a slice (empty, whatever `p`, for a count of 0).
///
/// # Safety
/// For `count > 0`, a non-null aligned `p` must point to `count` valid items that no one writes while
/// the slice lives.
pub(crate) unsafe fn slice<'a, T>(p: *const T, count: usize, what: &str) -> ApiResult<&'a [T]> {
    checked_bytes::<T>(count, what)?;
    if count == 0 {
        return Ok(&[]);
    }
    if p.is_null() || !p.is_aligned() {
        return Err(null_error(what, p.is_null()));
    }
    // SAFETY: non-null, aligned, the byte size fits isize (checked above); `count` valid items by the
    // caller's contract.
    Ok(unsafe { std::slice::from_raw_parts(p, count) })
}

/// `count` items at `p` as an exclusive slice (an output array); see [`slice`].
///
/// # Safety
/// As [`slice`], and nothing else may read or write those items while the slice lives.
pub(crate) unsafe fn slice_mut<'a, T>(p: *mut T, count: usize, what: &str) -> ApiResult<&'a mut [T]> {
    checked_bytes::<T>(count, what)?;
    if count == 0 {
        return Ok(&mut []);
    }
    if p.is_null() || !p.is_aligned() {
        return Err(null_error(what, p.is_null()));
    }
    // SAFETY: as in `slice`, and exclusive by the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, count) })
}

/// Refuses an output array that overlaps an input one (the call would read what it writes).
pub(crate) fn disjoint<A, B>(a: &[A], b: &[B], what: &str) -> ApiResult {
    let (a0, a1) = (a.as_ptr() as usize, a.as_ptr() as usize + size_of_val(a));
    let (b0, b1) = (b.as_ptr() as usize, b.as_ptr() as usize + size_of_val(b));
    if a0 < b1 && b0 < a1 {
        return Err(ApiError::invalid(format!("{what}: the output array overlaps the input")));
    }
    Ok(())
}

/// A C string argument as UTF-8 text.
///
/// # Safety
/// A non-null `p` must point to a NUL-terminated string that lives for the call.
pub(crate) unsafe fn text<'a>(p: *const c_char, what: &str) -> ApiResult<&'a str> {
    if p.is_null() {
        return Err(null_error(what, true));
    }
    // SAFETY: non-null and NUL-terminated by the caller's contract.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str().map_err(|_| ApiError::invalid(format!("{what}: is not UTF-8 text")))
}

/// The message of this thread's last failed call ("" if none has failed), valid until the next call
/// on this thread fails. Calls that succeed leave it as it was.
#[unsafe(no_mangle)]
pub extern "C" fn kds_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// The name of status code `status` ("KDS_OK", "KDS_ERROR_NULL_POINTER", ...; "unknown status" for
/// a number that is none of them). A static string.
#[unsafe(no_mangle)]
pub extern "C" fn kds_status_name(status: i32) -> *const c_char {
    let name: &'static CStr = match status {
        0 => c"KDS_OK",
        1 => c"KDS_ERROR_NULL_POINTER",
        2 => c"KDS_ERROR_INVALID_ARGUMENT",
        3 => c"KDS_ERROR_OUT_OF_RANGE",
        4 => c"KDS_ERROR_NON_FINITE",
        5 => c"KDS_ERROR_OVERFLOW",
        6 => c"KDS_ERROR_IO",
        7 => c"KDS_ERROR_FORMAT",
        8 => c"KDS_ERROR_EMPTY_SCENE",
        9 => c"KDS_ERROR_INTERNAL",
        _ => c"unknown status",
    };
    name.as_ptr()
}

/// The library's version ("0.2.0"), a static string.
#[unsafe(no_mangle)]
pub extern "C" fn kds_version() -> *const c_char {
    const VERSION: &CStr = match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
        Ok(v) => v,
        Err(_) => panic!("the version has a NUL"),
    };
    VERSION.as_ptr()
}
