//! The error every reader of user files returns: the file, the place in it, what is wrong and
//! how to fix it. Readers never panic on bad input.

use std::path::{Path, PathBuf};

#[derive(Debug, Clone, thiserror::Error)]
#[error("{path}: {place}: {message}\n  help: {help}", path = .path.display())]
#[non_exhaustive]
pub struct InputError {
    pub path: PathBuf,
    /// "line 12", "12:5", "vertex 40", "byte 1024", ...
    pub place: String,
    pub message: String,
    pub help: String,
}

impl InputError {
    pub(crate) fn new(path: &Path, place: impl Into<String>, message: impl Into<String>, help: impl Into<String>) -> InputError {
        InputError { path: path.to_owned(), place: place.into(), message: message.into(), help: help.into() }
    }
}

/// "LINE:COL" (both from 1) of byte `offset` in `text`.
pub(crate) fn line_col(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    format!("{line}:{col}")
}
