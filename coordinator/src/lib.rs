//! # cgps-coordinator (filled by its issue)
