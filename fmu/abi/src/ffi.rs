//! Reading an exported function's arguments: each helper's safety contract is the FMI standard's
//! (the host passes arrays of the stated lengths and NUL-terminated strings); NULL is checked.

use std::ffi::{CStr, c_char};

/// A slice from a C array, or None if the pointer is NULL while n > 0.
///
/// # Safety
/// A non-NULL `p` points at `n` valid elements that outlive the slice.
pub unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: the host passes an array of n elements (the standards' contract).
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

/// [`slice`] for an array the function writes.
///
/// # Safety
/// As for [`slice`], and nothing else refers to the array meanwhile.
pub unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: as for `slice`.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// Reads a C string (fmi2String and fmi3String alike), None for NULL or invalid UTF-8.
///
/// # Safety
/// A non-NULL `s` is NUL-terminated and outlives the result.
pub unsafe fn str_arg<'a>(s: *const c_char) -> Option<&'a str> {
    if s.is_null() {
        None
    } else {
        // SAFETY: a non-NULL string from the host is NUL-terminated (the standards' contract).
        unsafe { CStr::from_ptr(s) }.to_str().ok()
    }
}

/// Percent-decodes a `file:` URI (`file:///abs` or `file:/abs`) to a path; None if it is not one.
pub fn resource_path(uri: &str) -> Option<String> {
    let rest = uri
        .strip_prefix("file://")
        .or_else(|| uri.strip_prefix("file:"))?;
    let bytes = rest.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes.get(i + 1..i + 3).and_then(|h| std::str::from_utf8(h).ok());
        match (bytes[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(b)) => {
                out.push(b);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    let path = String::from_utf8(out).ok()?;
    path.starts_with('/').then_some(path)
}

/// What a caught panic says.
pub fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// What instantiating an FMI 3 interface an FMU does not declare does: a log line saying `why`
/// (when the host gave a logger), then NULL. Never unwinds.
///
/// # Safety
/// `log_message` and `env` are what the host passed to the instantiate function.
pub unsafe fn refuse_interface3(
    log_message: crate::sys3::fmi3LogMessageCallback,
    env: crate::sys3::fmi3InstanceEnvironment,
    func: &str,
    why: &str,
) -> crate::sys3::fmi3Instance {
    let _ = std::panic::catch_unwind(|| {
        if let Some(logger) = log_message {
            let msg = std::ffi::CString::new(format!("{func}: {why}").replace('\0', " ")).unwrap_or_default();
            // SAFETY: the host's callback with NUL-terminated strings that outlive the call.
            unsafe {
                logger(
                    env,
                    crate::sys3::fmi3Error,
                    c"logStatusError".as_ptr(),
                    msg.as_ptr(),
                )
            };
        }
    });
    std::ptr::null_mut()
}
