//! Root package: owns the multi-process tests in `tests/`. The product binaries live in `processes/`.
