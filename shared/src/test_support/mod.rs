//! Support for tests (feature `test-support`): the counting allocator.

pub mod alloc_count;
