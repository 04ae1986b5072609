//! Fuzzing the simulator's parsers of outside data on the stable toolchain (see
//! `tests::fuzz`): arena files and fault lists answer any input with a value or an error.

use sim::arena::Arena;
use sim::faults::FaultPlan;

#[test]
fn arena_files_never_panic_the_parser() {
    let tokens: &[&[u8]] = &[b"[[gates]]\n", b"[[obstacles]]\n", b"[gates.tag]\n", b" = [", b"], ", b"-1e300"];
    tests::fuzz::fuzz("arena", tokens, |bytes| {
        if let Ok(text) = std::str::from_utf8(bytes) {
            let _ = Arena::from_toml_str(text, "fuzz.toml");
        }
    });
}

#[test]
fn fault_lists_never_panic_the_parser() {
    let tokens: &[&[u8]] = &[b"@", b"+", b"=", b"\", \"", b"gust", b"tag-occlusion"];
    tests::fuzz::fuzz("fault_list", tokens, |bytes| {
        if let Ok(text) = std::str::from_utf8(bytes)
            && let Ok(plan) = FaultPlan::from_toml_str(text, "fuzz.toml")
        {
            for f in &plan.faults {
                assert_eq!(f.to_string().parse::<sim::faults::Fault>().as_ref(), Ok(f), "round trip of {f}");
            }
        }
    });
}
