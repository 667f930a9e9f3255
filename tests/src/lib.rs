//! Integration tests of gpmp live in `tests/`; this library is empty on purpose.
