//! rlg-source's integration tests, one binary: the frame assembler against
//! recorded and generated frame streams (`assemble`), and SocketCAN where
//! the machine has it (`vcan`).

mod assemble;
mod vcan;
