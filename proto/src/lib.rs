//! # cgps-proto
//!
//! The `cgps.v1` gRPC protocol (`proto/cgps/v1/cgps.proto`), the conventions every cgps server
//! and client follows on the wire, and the one set of conversions between wire and core types.
//!
//! | module | what it holds |
//! |---|---|
//! | [`pb`] | the generated messages, clients and servers |
//! | [`packed`] | `TrajectoryDistribution` and `StateSamples`, whose packed doubles are coded in bulk |
//! | [`doubles`] | `Doubles`: a packed double field kept in its wire bytes, a slice of the received message |
//! | [`codec`] | the gRPC codec of the services: prost's, with the encode buffer reserved to the message's length |
//! | [`convert`] | `TryFrom<pb::X>` for core types (errors name the field) and `From<core::X>` for `pb::X` |
//! | [`status`] | [`FieldError`] and the mapping of bad input to `INVALID_ARGUMENT` with `google.rpc.BadRequest` |
//! | [`limits`] | message-size limits and the protocol version |
//! | [`client`] | lazily connected channels with TLS, token and trace context |
//! | [`auth`] | the bearer-token check (constant time) and the client-side interceptor |
//! | [`trace_context`] | W3C `traceparent` in gRPC metadata |
//! | [`serving`] | health, reflection, TLS files and the `/metrics` endpoint shared by every server |

pub mod auth;
pub mod client;
pub mod codec;
pub mod convert;
pub mod doubles;
pub mod limits;
pub mod packed;
pub mod serving;
pub mod status;
pub mod trace_context;

/// The generated `cgps.v1` code.
#[allow(missing_docs, clippy::all)]
pub mod pb {
    tonic::include_proto!("cgps.v1");

    pub use crate::packed::{StateSamples, TrajectoryDistribution};

    /// The encoded file descriptor set of `cgps.v1`, for server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] =
        tonic::include_file_descriptor_set!("cgps_v1_descriptor");
}

pub use limits::{MAX_CLIENT_MESSAGE_BYTES, MAX_JOB_MESSAGE_BYTES, PROTOCOL_VERSION};
pub use status::{FieldError, core_error_status};
