//! Embeds an rpath to libtorch in every rl-controller artefact (binary, tests, benches), so that
//! they run without `LD_LIBRARY_PATH`. `LIBTORCH` comes from `.cargo/config.toml`; the CUDA
//! runtime libraries that `libtorch_cpu.so` links are found through its own `$ORIGIN` rpath,
//! because `scripts/bootstrap` unpacks them beside `torch/` in the wheel layout.

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-changed=build.rs");
    let Some(libtorch) = std::env::var_os("LIBTORCH") else {
        println!(
            "cargo:warning=LIBTORCH is not set: run scripts/bootstrap (or `make test`) from the repository root"
        );
        return;
    };
    let lib = PathBuf::from(libtorch).join("lib");
    // Canonicalise so that the rpath survives `.deps/libtorch` being a symlink into the cache.
    let lib = lib.canonicalize().unwrap_or(lib);
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
}
