//! Compiles the wire contract in `proto/` with protox (a protobuf compiler in pure Rust, so
//! no system `protoc` is needed) and generates the tonic server and client.
//!
//! The encoded descriptor set is also written to `OUT_DIR/keygrasp_descriptor.bin`: the
//! service embeds it for gRPC server reflection (v1 and v1alpha).

use protox::prost::Message;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let protos = ["keygrasp/v1/keygrasp.proto"];
    println!("cargo:rerun-if-changed=proto");
    let descriptor_set = protox::compile(protos, ["proto"])?;
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(
        out_dir.join("keygrasp_descriptor.bin"),
        descriptor_set.encode_to_vec(),
    )?;
    tonic_prost_build::configure()
        .build_client(true)
        .build_server(true)
        .compile_fds(descriptor_set)?;
    Ok(())
}
