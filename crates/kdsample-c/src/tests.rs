//! The C API called as C calls it (through its exported functions, with raw pointers): answers equal
//! the Rust library's and brute force's, every bad input gets its status and a message, the header is
//! what cbindgen makes of the code.

mod answers;
mod errors;
mod header;
