//! Cooperative cancellation of long computations, per thread.
//!
//! A run's start-up (the initial trajectories, the demonstration fit) can take minutes, on
//! threads made for it alone. Their owner gives each of those threads the run's flag
//! ([`install`], e.g. from a rayon pool's start handler), and raises it to stop them. The long
//! loops ([`crate::ilqg::optimize`], the policy fit) look at it once per iteration and end with
//! [`CoreError::Cancelled`]. A thread without a flag is never stopped this way, so every other
//! caller computes exactly as it would without this module.

use std::cell::RefCell;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::{CoreError, Result};

thread_local! {
    static FLAG: RefCell<Option<Arc<AtomicBool>>> = const { RefCell::new(None) };
}

/// Makes `flag` this thread's cancel flag.
pub fn install(flag: Arc<AtomicBool>) {
    FLAG.with(|f| *f.borrow_mut() = Some(flag));
}

/// Whether this thread's flag is raised.
pub fn requested() -> bool {
    FLAG.with(|f| f.borrow().as_ref().is_some_and(|flag| flag.load(Ordering::Relaxed)))
}

/// `Err(Cancelled)` once this thread's flag is raised.
pub fn check() -> Result<()> {
    if requested() { Err(CoreError::Cancelled) } else { Ok(()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_thread_given_the_flag_sees_it() {
        let flag = Arc::new(AtomicBool::new(false));
        let given = {
            let flag = flag.clone();
            std::thread::spawn(move || {
                install(flag.clone());
                while check().is_ok() {
                    std::thread::yield_now();
                }
                check()
            })
        };
        let other = std::thread::spawn(check);
        flag.store(true, Ordering::Relaxed);
        assert_eq!(given.join().expect("joins"), Err(CoreError::Cancelled));
        assert_eq!(other.join().expect("joins"), Ok(()));
        assert!(!requested(), "the test's own thread has no flag");
    }
}
