//! Assertion macros.

/// Asserts that `result` is an error matching `pattern`, printing it otherwise.
#[macro_export]
macro_rules! assert_err {
    ($result:expr, $pattern:pat) => {
        match $result {
            Err($pattern) => {}
            Err(other) => panic!("unexpected error: {other:?}"),
            Ok(_) => panic!("expected an error, got Ok"),
        }
    };
}
