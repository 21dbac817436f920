//! The CLI's errors: anything wrong with what the user gave (arguments, files, values) is a
//! [`UserError`] and exits with code 2 after one line on stderr ([`exit_code`]); other failures exit
//! with 1. Usage errors from clap exit with 2.

/// A problem with the user's input: one line, exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UserError(pub String);

/// `message` as a [`UserError`] in an `anyhow::Error`: what the commands return for bad input.
pub fn user(message: String) -> anyhow::Error {
    anyhow::Error::new(UserError(message))
}

/// 2 when the user can fix the problem by changing the input or the arguments, else 1.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    let user = e.chain().any(|c| {
        c.is::<UserError>()
            || c.is::<gigavox_bench::BenchError>()
            || c.downcast_ref::<gigavox_store::Error>()
                .is_some_and(gigavox_store::Error::is_user_error)
    });
    if user { 2 } else { 1 }
}
