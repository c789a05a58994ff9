//! The generated gRPC types of `proto/keygrasp/v1/keygrasp.proto` (package `keygrasp.v1`)
//! and the encoded descriptor set served by reflection.

#![allow(missing_docs, clippy::all, clippy::pedantic)]

/// Package `keygrasp.v1`: messages, the `GraspPlanner` server and client.
pub mod v1 {
    tonic::include_proto!("keygrasp.v1");
}

/// The encoded `FileDescriptorSet` of the wire contract, for server reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/keygrasp_descriptor.bin"));
