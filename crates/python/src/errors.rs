//! The workspace's errors as Python exceptions, with the CLI's one-line
//! message (the error and its causes joined with ": ", a cause the line
//! already holds not repeated): `OSError` where a file could not be read
//! or written, `ValueError` for everything else the caller gave.

use pyo3::PyErr;
use pyo3::exceptions::{PyOSError, PyValueError};

/// The error and its causes on one line, as the CLI prints them.
pub fn one_line(e: &(dyn std::error::Error + 'static)) -> String {
    let mut msg = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !msg.contains(&text) {
            msg = format!("{msg}: {text}");
        }
        cause = c.source();
    }
    msg.replace('\n', " ")
}

/// Whether `e` is about a file that could not be read, decoded or written.
fn is_file_error(e: &(dyn std::error::Error + 'static)) -> bool {
    let mut cur: Option<&(dyn std::error::Error + 'static)> = Some(e);
    while let Some(c) = cur {
        if c.is::<std::io::Error>() {
            return true;
        }
        if let Some(s) = c.downcast_ref::<sequence::SequenceError>()
            && matches!(
                s,
                sequence::SequenceError::Io { .. }
                    | sequence::SequenceError::Depth { .. }
                    | sequence::SequenceError::Write { .. }
            )
        {
            return true;
        }
        if let Some(r) = c.downcast_ref::<depth_render::RenderError>()
            && matches!(
                r,
                depth_render::RenderError::Io { .. }
                    | depth_render::RenderError::Image { .. }
                    | depth_render::RenderError::File { .. }
            )
        {
            return true;
        }
        cur = c.source();
    }
    false
}

/// `e` as an `OSError` (file errors) or a `ValueError`.
pub fn to_py(e: &(dyn std::error::Error + 'static)) -> PyErr {
    let msg = one_line(e);
    if is_file_error(e) {
        PyOSError::new_err(msg)
    } else {
        PyValueError::new_err(msg)
    }
}

/// [`to_py`] of a tracker error; a setting is named as its keyword
/// (`resample-when` as `resample_when`), an input field as it is.
pub fn track_error(e: tracker::track::TrackError) -> PyErr {
    use tracker::track::{ConfigField, TrackError};
    match &e {
        TrackError::Config { field, reason, .. } => {
            let name = match field {
                ConfigField::Setting(flag) => flag.replace('-', "_"),
                ConfigField::Input(name) => name.to_string(),
            };
            PyValueError::new_err(format!("{name}: {reason}"))
        }
        _ => to_py(&e),
    }
}
