//! Cross-crate integration tests live in `tests/tests/`; this library is empty on purpose (a package
//! needs a target, and the tests need none of their own code yet).
