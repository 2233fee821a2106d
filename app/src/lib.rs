//! The Dorsal workbench as a library: the runtime loop (and, in the binary, the commands).

pub mod runtime;
