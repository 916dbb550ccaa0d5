//! Integration tests for ftc live in `tests/tests/`.
