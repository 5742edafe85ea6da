//! # cgps-sim (filled by its issue)
