//! Builds the C++ shim over Bullet. Bullet must be the double-precision build (`bullet-float64`):
//! the shim is compiled with the same `-DBT_USE_DOUBLE_PRECISION` or the struct layouts differ.

fn main() {
    let bullet = match pkg_config::Config::new()
        .atleast_version("3.0")
        .probe("bullet-float64")
    {
        Ok(lib) => lib,
        Err(err) => {
            eprintln!(
                "comanip-sim needs Bullet in double precision (pkg-config `bullet-float64`).\n\
                 Install the Debian package libbullet-dev (`sudo apt-get install libbullet-dev`, \
                 or run scripts/setup.sh).\npkg-config said: {err}"
            );
            std::process::exit(1);
        }
    };

    let mut build = cxx_build::bridge("src/ffi.rs");
    build.file("cpp/shim.cc").std("c++17").flag_if_supported("-O2");
    for path in &bullet.include_paths {
        build.include(path);
    }
    // pkg-config gives the precision switch as a cflag; cc does not take raw cflags, so re-add defines.
    for (name, value) in &bullet.defines {
        build.define(name, value.as_deref());
    }
    build.define("BT_USE_DOUBLE_PRECISION", None);
    build.compile("comanip_sim_shim");

    println!("cargo:rerun-if-changed=src/ffi.rs");
    println!("cargo:rerun-if-changed=cpp/shim.cc");
    println!("cargo:rerun-if-changed=cpp/shim.h");
}
