// Builds the C++ side of the OpenVDB bridge (cpp/) and links Debian's OpenVDB 10.
fn main() {
    cxx_build::bridge("src/vdb/ffi.rs")
        .file("cpp/vdb_bridge.cc")
        .std("c++17")
        // cc follows the cargo profile; unoptimised test builds would sample ~19x slower.
        .opt_level(2)
        .flag_if_supported("-Wno-deprecated-declarations")
        // An Fp8 value is offset + scale * code, computed as the renderer computes it (Rust
        // never fuses the two): a fused one could round above the majorant built from it.
        .flag("-ffp-contract=off")
        .compile("nulltrack_vdb");
    for lib in ["openvdb", "tbb", "Imath-3_1"] {
        println!("cargo:rustc-link-lib={lib}");
    }
    for f in ["cpp/vdb_bridge.cc", "cpp/vdb_bridge.h", "src/vdb/ffi.rs"] {
        println!("cargo:rerun-if-changed={f}");
    }
}
