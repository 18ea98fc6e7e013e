//! What every user of llama.cpp in this crate shares, below both the `llama` backend
//! ([`super::llama`]) and the smoke check ([`crate::llama_check`]): llama.cpp's process-wide
//! runtime, and the check of a model path before llama.cpp sees it.

use std::path::Path;
use std::sync::OnceLock;

use llama_cpp_2::llama_backend::LlamaBackend;

use super::BackendError;

/// llama.cpp's process-wide backend: initialised once, shared by every engine in the process.
pub fn runtime() -> Result<&'static LlamaBackend, BackendError> {
    static RUNTIME: OnceLock<Result<LlamaBackend, String>> = OnceLock::new();
    RUNTIME
        .get_or_init(|| {
            // llama.cpp's logs go through tracing (quiet below warn, see ipc_types::logging).
            llama_cpp_2::send_logs_to_tracing(llama_cpp_2::LogOptions::default());
            LlamaBackend::init().map_err(|e| e.to_string())
        })
        .as_ref()
        .map_err(|e| BackendError::Failed(format!("llama.cpp backend init: {e}")))
}

/// What is wrong with a model path before llama.cpp sees it: missing, a directory, unreadable,
/// or not a GGUF file (its first four bytes are not `GGUF`). None when it looks like a model.
pub fn model_file_problem(path: &Path) -> Option<String> {
    use std::io::Read as _;
    let p = path.display();
    if path.is_dir() {
        return Some(format!(
            "model path {p} is a directory, not a GGUF file: give the .gguf file itself (--model PATH)"
        ));
    }
    if !path.exists() {
        return Some(format!(
            "model file {p} does not exist; run scripts/bootstrap to fetch SmolLM2, or give --model PATH"
        ));
    }
    let mut magic = [0u8; 4];
    match std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut magic)) {
        Err(e) => Some(format!("cannot load {p}: cannot read it ({e})")),
        Ok(()) if &magic != b"GGUF" => Some(format!(
            "cannot load {p}: it is not a GGUF file (it does not start with \"GGUF\"); is it a complete .gguf model?"
        )),
        Ok(()) => None,
    }
}
