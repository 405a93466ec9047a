//! The test runner of the test binaries whose tests depend on what the machine
//! has at run time (a CUDA device, libclang, VTK): built with `harness = false`
//! (Cargo.toml) on libtest-mimic, which takes the usual `cargo test` arguments.
//! A test whose requirement is missing is reported as `ignored`, counted in the
//! summary line, and the reason is printed once above the results, so that a
//! machine without a GPU shows "17 ignored", not "17 passed". Include it with
//! `#[macro_use] #[path = "harness/mod.rs"] mod harness;`.

/// A test: its name, the requirement it needs (a key of `missing`), and its body.
pub type Test = (&'static str, &'static str, fn());

/// Runs `tests`. `missing(requirement)` says why a requirement is not met (None: it
/// is). When `required_env` is set to 1 in the environment, a missing requirement
/// fails the tests that need it instead of ignoring them (CI on a machine that has it).
pub fn run(
    tests: Vec<Test>,
    missing: impl Fn(&str) -> Option<String>,
    required_env: &[(&str, &str)],
) -> ! {
    use libtest_mimic::{Arguments, Completion, Failed, Trial};
    let args = Arguments::from_args();
    let mut reasons: Vec<(&str, Option<String>)> = Vec::new();
    for &(_, req, _) in &tests {
        if !reasons.iter().any(|(r, _)| *r == req) {
            reasons.push((req, missing(req)));
        }
    }
    let why = |req: &str| {
        reasons
            .iter()
            .find(|(r, _)| *r == req)
            .and_then(|(_, w)| w.clone())
    };
    let required = |req: &str| {
        required_env
            .iter()
            .any(|(r, var)| *r == req && std::env::var(var).is_ok_and(|v| v == "1"))
    };
    for (req, w) in &reasons {
        if let Some(w) = w {
            let n = tests.iter().filter(|t| t.1 == *req).count();
            if required(req) {
                println!("requirement {req} missing but required: {n} tests fail: {w}");
            } else {
                println!("ignored: {n} tests that need {req}: {w}");
            }
        }
    }
    let trials = tests
        .into_iter()
        .map(|(name, req, body)| {
            let reason = why(req);
            let must = required(req);
            Trial::ignorable_test(name, move || match reason {
                Some(w) if must => Err(Failed::from(format!("{req} is required but missing: {w}"))),
                Some(w) => Ok(Completion::ignored_with(w)),
                None => {
                    body();
                    Ok(Completion::Completed)
                }
            })
        })
        .collect();
    libtest_mimic::run(&args, trials).exit()
}

/// `tests![req => a, b, c]`: the `Test` list of functions `a`, `b`, `c`.
macro_rules! tests {
    ($($req:literal => [$($f:ident),* $(,)?]),* $(,)?) => {
        vec![$($((stringify!($f), $req, $f as fn())),*),*]
    };
}
