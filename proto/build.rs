//! Generates the `cgps.v1` code with protox (no system `protoc`) and writes the encoded file
//! descriptor set that the servers' reflection service publishes.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto");
    let mut compiler = protox::Compiler::new(["proto"])?;
    compiler.include_source_info(true).include_imports(true);
    compiler.open_file("cgps/v1/cgps.proto")?;
    let fds = compiler.file_descriptor_set();
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out_dir.join("cgps_v1_descriptor.bin"), compiler.encode_file_descriptor_set())?;
    // The two bulk messages have a hand-written codec (src/packed.rs); the wire format is the
    // one declared in the .proto. The services' gRPC codec reserves each message's length
    // before encoding it (src/codec.rs).
    tonic_prost_build::configure()
        .build_client(true)
        .build_server(true)
        .codec_path("crate::codec::ReservingCodec")
        .extern_path(".cgps.v1.TrajectoryDistribution", "crate::packed::TrajectoryDistribution")
        .extern_path(".cgps.v1.StateSamples", "crate::packed::StateSamples")
        .compile_fds(fds)?;
    Ok(())
}
