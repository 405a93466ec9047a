//! The test runner of the test binaries whose tests depend on what the machine
//! has at run time (a CUDA device, libclang, VTK): built with `harness = false`
//! (Cargo.toml) on libtest-mimic, which takes the usual `cargo test` arguments.
//! A test whose requirement is missing is reported as `ignored`, with the reason
//! on its line, and counted in the summary line, so that a machine without a GPU
//! shows "17 ignored", not "17 passed". Include it with
//! `#[macro_use] #[path = "harness/mod.rs"] mod harness;`.

/// A test: its name, the requirement it needs (a key of `missing`), and its body.
pub type Test = (&'static str, &'static str, fn());

/// Runs `tests`. `missing(requirement)` says why a requirement is not met (None: it
/// is); it is asked once per requirement, when the first test that needs it runs,
/// so that tests filtered out never trigger an install. When `required_env` names
/// an environment variable set to 1 for a requirement, a missing requirement fails
/// the tests that need it instead of ignoring them (CI on a machine that has it).
pub fn run(
    tests: Vec<Test>,
    missing: fn(&str) -> Option<String>,
    required_env: &'static [(&'static str, &'static str)],
) -> ! {
    use libtest_mimic::{Arguments, Completion, Failed, Trial};
    use std::sync::Mutex;
    /// (requirement, why it is missing) of the requirements asked so far
    type Known = Vec<(&'static str, Option<String>)>;
    static KNOWN: Mutex<Known> = Mutex::new(Vec::new());
    let args = Arguments::from_args();
    let trials = tests
        .into_iter()
        .map(|(name, req, body)| {
            Trial::ignorable_test(name, move || {
                let reason = {
                    let mut known = KNOWN.lock().unwrap_or_else(|e| e.into_inner());
                    match known.iter().find(|(r, _)| *r == req) {
                        Some((_, w)) => w.clone(),
                        None => {
                            let w = missing(req);
                            known.push((req, w.clone()));
                            w
                        }
                    }
                };
                let required = required_env
                    .iter()
                    .any(|(r, var)| *r == req && std::env::var(var).is_ok_and(|v| v == "1"));
                match reason {
                    Some(w) if required => {
                        Err(Failed::from(format!("{req} is required but missing: {w}")))
                    }
                    Some(w) => Ok(Completion::ignored_with(format!("needs {req}: {w}"))),
                    None => {
                        body();
                        Ok(Completion::Completed)
                    }
                }
            })
        })
        .collect();
    libtest_mimic::run(&args, trials).exit()
}

/// `tests![req => [a, b, c], ...]`: the `Test` list of functions `a`, `b`, `c`.
#[allow(unused_macros)]
macro_rules! tests {
    ($($req:literal => [$($f:ident),* $(,)?]),* $(,)?) => {
        vec![$($((stringify!($f), $req, $f as fn())),*),*]
    };
}
