//! # cgps-worker (filled by its issue)
