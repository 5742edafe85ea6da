//! # cgps-proto (filled by its issue)
